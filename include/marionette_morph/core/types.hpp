// Common numeric types and the package's error type. ROS-free.
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>

namespace marionette_morph {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using Vector3 = Eigen::Vector3d;
using Matrix3 = Eigen::Matrix3d;

/// Every error the core reports to its users: bad input, bad configuration.
/// The message names the problem (file, line, field, joint, sample).
class MorphError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace marionette_morph
