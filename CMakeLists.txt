cmake_minimum_required(VERSION 3.16)  # SUNDIALS' config needs CMP0057 (IN_LIST)
project(marionette_morph CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
add_compile_options(-Wall -Wextra)
# The optimizer is dense small linear algebra (Eigen) and dual numbers: code for the
# CPU it is built on (AVX2/FMA or wider) runs the puppet's Riccati equations and
# derivatives faster than baseline x86-64 (the puppet's 0.25 s window 0.85 -> 0.65 s, the
# arm -10 % instructions). The package is built from source
# where it runs; for binaries that must run on other CPUs, configure with
# -DMARIONETTE_MORPH_NATIVE_ARCH=OFF. (Every Eigen-using translation unit gets the same
# flags; no Eigen object crosses into a library built otherwise.)
option(MARIONETTE_MORPH_NATIVE_ARCH "Compile for the build machine's CPU (-march=native -mno-avx512f)" ON)
if(MARIONETTE_MORPH_NATIVE_ARCH)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native MARIONETTE_MORPH_HAS_MARCH_NATIVE)
  if(MARIONETTE_MORPH_HAS_MARCH_NATIVE)
    # Without AVX-512: Eigen's AVX-512 kernels trip GCC 12's -Wmaybe-uninitialized in
    # its own intrinsics headers (measured: AVX-512 about 20 % faster on the puppet).
    add_compile_options(-march=native -mno-avx512f)
  endif()
endif()

# Sanitizers (scripts/test --sanitize address,undefined | thread): every target of the
# package instrumented, with frame pointers and debug lines for the reports. SUNDIALS
# (C, built by scripts/sundials) and the system's libraries are not instrumented.
# Line tables only (-g1): the reports' files and lines, without full debug information.
set(MARIONETTE_MORPH_SANITIZE "" CACHE STRING "Comma-separated -fsanitize= list (e.g. address,undefined or thread); empty: none")
if(MARIONETTE_MORPH_SANITIZE)
  add_compile_options(-fsanitize=${MARIONETTE_MORPH_SANITIZE} -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=${MARIONETTE_MORPH_SANITIZE})
  message(STATUS "marionette_morph: built with -fsanitize=${MARIONETTE_MORPH_SANITIZE}")
endif()
# libFuzzer harnesses (scripts/fuzz; clang only): the whole package is compiled with the
# fuzzer's coverage instrumentation, so that it is the readers' branches, not only the
# harnesses', that guide the fuzzer.
option(MARIONETTE_MORPH_FUZZ "Build the libFuzzer harnesses fuzz_<name> (clang only)" OFF)
if(MARIONETTE_MORPH_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

set(ROS_COMPONENTS roscpp actionlib actionlib_msgs std_msgs std_srvs geometry_msgs sensor_msgs
  trajectory_msgs visualization_msgs tf2_ros rosbag)
find_package(catkin REQUIRED COMPONENTS message_generation ${ROS_COMPONENTS})
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(SUNDIALS REQUIRED COMPONENTS cvodes arkode nvecserial sunmatrixdense sunlinsoldense)
message(STATUS "SUNDIALS ${SUNDIALS_VERSION} from ${SUNDIALS_DIR} (scripts/sundials builds an optimized one)")
find_package(urdfdom REQUIRED)  # the URDF parser only (no ROS): model files

add_message_files(FILES
  StringState.msg StringTrajectoryPoint.msg StringTrajectory.msg StringSetpoints.msg
  SkeletonFrame.msg SkeletonTrajectory.msg PerformanceState.msg)
add_action_files(FILES Morph.action)
generate_messages(DEPENDENCIES std_msgs geometry_msgs trajectory_msgs actionlib_msgs)

catkin_package(
  INCLUDE_DIRS include
  LIBRARIES marionette_morph_core marionette_morph_ros
  CATKIN_DEPENDS message_runtime ${ROS_COMPONENTS}
)

# ---------------------------------------------------------------------------
# The ROS-free morphing core: model, integration, optimizer, maps, file I/O.
add_library(marionette_morph_core STATIC
  src/core/model.cpp
  src/core/model_derivatives.cpp
  src/core/kinematics.cpp
  src/core/paper_arm.cpp
  src/core/statics.cpp
  src/core/allocator.cpp
  src/core/lyapunov.cpp
  src/integration/dense_trajectory.cpp
  src/integration/cvodes_integrator.cpp
  src/pronto/problem.cpp
  src/pronto/cost.cpp
  src/pronto/constraints.cpp
  src/pronto/cost_terms.cpp
  src/pronto/lq_solvers.cpp
  src/pronto/projection.cpp
  src/pronto/solver.cpp
  src/pronto/options.cpp
  src/core/cubic_spline.cpp
  src/mapping/desired_trajectory.cpp
  src/mapping/source_map.cpp
  src/mapping/skeleton.cpp
  src/mapping/smoothing.cpp
  src/mapping/euler_angles.cpp
  src/io/csv.cpp
  src/io/input_limits.cpp
  src/io/bvh.cpp
  src/io/bvh_map.cpp
  src/io/model_file.cpp
  src/io/result_writer.cpp
  src/io/morph_job.cpp
)
target_include_directories(marionette_morph_core PUBLIC include)
find_package(Threads REQUIRED)
target_link_libraries(marionette_morph_core PUBLIC Eigen3::Eigen yaml-cpp
  SUNDIALS::cvodes SUNDIALS::arkode SUNDIALS::nvecserial SUNDIALS::sunmatrixdense SUNDIALS::sunlinsoldense
  urdfdom::urdfdom_model Threads::Threads)
target_compile_definitions(marionette_morph_core PUBLIC
  MARIONETTE_MORPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(marionette_morph_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

# ---------------------------------------------------------------------------
# The ROS layer: message conversions, the action server, the controller (thin).
add_library(marionette_morph_ros STATIC
  src/ros/conversions.cpp
  src/ros/performance.cpp
  src/ros/morph_server.cpp
  src/ros/master_reconnect.cpp
  src/ros/marionette_controller.cpp
)
target_include_directories(marionette_morph_ros PUBLIC include ${catkin_INCLUDE_DIRS})
target_link_libraries(marionette_morph_ros PUBLIC marionette_morph_core ${catkin_LIBRARIES})
add_dependencies(marionette_morph_ros ${PROJECT_NAME}_generate_messages_cpp)

add_executable(morph_server nodes/morph_server_node.cpp)
target_link_libraries(morph_server marionette_morph_ros)
add_executable(marionette_controller nodes/marionette_controller_node.cpp)
target_link_libraries(marionette_controller marionette_morph_ros)
add_executable(morph_client tools/morph_client.cpp)
target_link_libraries(morph_client marionette_morph_ros)

# Offline command-line tool (scripts/morph runs it).
add_executable(morph tools/morph_cli.cpp)
target_link_libraries(morph marionette_morph_core)

# The harnesses' executables (scripts/fuzz: clang, with the sanitizers of MARIONETTE_MORPH_SANITIZE).
if(MARIONETTE_MORPH_FUZZ)
  add_library(marionette_morph_fuzz_harnesses STATIC test/fuzz/harnesses.cpp)
  target_link_libraries(marionette_morph_fuzz_harnesses PUBLIC marionette_morph_ros)
  foreach(harness bvh csv modelYaml urdf config options goalMessage goalFields)
    add_executable(fuzz_${harness} test/fuzz/fuzz_main.cpp)
    target_compile_definitions(fuzz_${harness} PRIVATE MARIONETTE_MORPH_FUZZ_HARNESS=${harness})
    target_link_options(fuzz_${harness} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz_${harness} marionette_morph_fuzz_harnesses)
  endforeach()
endif()

# Benchmark programs (not tests): doc/performance.md says how to run them.
find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(bench_morph benchmark/bench_morph.cpp)
  target_link_libraries(bench_morph marionette_morph_core benchmark::benchmark)
  add_executable(bench_model benchmark/bench_model.cpp)
  target_link_libraries(bench_model marionette_morph_core benchmark::benchmark)
endif()

install(TARGETS marionette_morph_core marionette_morph_ros morph morph_server marionette_controller morph_client
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY include/${PROJECT_NAME}/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
install(DIRECTORY config data launch rviz urdf scripts DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

# ---------------------------------------------------------------------------
if(CATKIN_ENABLE_TESTING)
  catkin_add_gtest(test_model test/test_model.cpp)
  target_link_libraries(test_model marionette_morph_core gtest_main)
  catkin_add_gtest(test_integration test/test_integration.cpp)
  target_link_libraries(test_integration marionette_morph_core gtest_main)
  catkin_add_gtest(test_pronto test/test_pronto.cpp)
  target_link_libraries(test_pronto marionette_morph_core gtest_main)
  catkin_add_gtest(test_puppet test/test_puppet.cpp)
  target_link_libraries(test_puppet marionette_morph_core gtest_main)
  catkin_add_gtest(test_cost test/test_cost.cpp)
  target_link_libraries(test_cost marionette_morph_core gtest_main)
  catkin_add_gtest(test_constraints test/test_constraints.cpp)
  target_link_libraries(test_constraints marionette_morph_core gtest_main)
  catkin_add_gtest(test_mapping test/test_mapping.cpp)
  target_link_libraries(test_mapping marionette_morph_core gtest_main)
  catkin_add_gtest(test_cli test/test_cli.cpp)
  target_link_libraries(test_cli marionette_morph_core gtest_main)
  target_compile_definitions(test_cli PRIVATE
    MORPH_EXECUTABLE="$<TARGET_FILE:morph>"
    TOOL_EXECUTABLES="$<TARGET_FILE:morph>,$<TARGET_FILE:morph_client>,$<TARGET_FILE:morph_server>,$<TARGET_FILE:marionette_controller>,$<TARGET_FILE:soak_morph_server>")
  add_dependencies(test_cli morph morph_client morph_server marionette_controller soak_morph_server)
  catkin_add_gtest(test_bvh test/test_bvh.cpp)
  target_link_libraries(test_bvh marionette_morph_core gtest_main)
  catkin_add_gtest(test_bvh_map test/test_bvh_map.cpp)
  target_link_libraries(test_bvh_map marionette_morph_core gtest_main)
  catkin_add_gtest(test_conversions test/test_conversions.cpp)
  target_link_libraries(test_conversions marionette_morph_ros gtest_main)
  # The fuzzers' kept inputs, through the same harnesses (scripts/fuzz runs libFuzzer).
  catkin_add_gtest(test_fuzz_regressions test/test_fuzz_regressions.cpp test/fuzz/harnesses.cpp)
  target_link_libraries(test_fuzz_regressions marionette_morph_ros gtest_main)
  target_include_directories(test_fuzz_regressions PRIVATE test)
  # Faults survived (a gtest that starts and restarts its own roscore and the nodes).
  catkin_add_gtest(test_faults test/ros/test_faults.cpp)
  target_link_libraries(test_faults marionette_morph_ros)
  add_dependencies(test_faults morph_server marionette_controller morph_client)
  target_compile_definitions(test_faults PRIVATE
    MORPH_SERVER_EXECUTABLE="$<TARGET_FILE:morph_server>"
    MARIONETTE_CONTROLLER_EXECUTABLE="$<TARGET_FILE:marionette_controller>"
    MORPH_CLIENT_EXECUTABLE="$<TARGET_FILE:morph_client>")

  # The package installed (staged under a temporary DESTDIR) and run from there alone.
  catkin_add_gtest(test_install test/test_install.cpp)
  target_link_libraries(test_install gtest_main)
  add_dependencies(test_install morph morph_server marionette_controller morph_client)
  target_compile_definitions(test_install PRIVATE BUILD_DIR="${PROJECT_BINARY_DIR}"
    MARIONETTE_MORPH_INSTALL_PREFIX="${CMAKE_INSTALL_PREFIX}")

  # rostests: real roscore, real nodes, real actionlib clients.
  find_package(rostest REQUIRED)
  # marionette_rostest(NAME LAUNCH SOURCE [NEEDS executables...]): a gtest rostest
  # linked with the ROS layer, built after the nodes its launch file starts.
  function(marionette_rostest name launch source)
    add_rostest_gtest(${name} ${launch} ${source})
    target_link_libraries(${name} marionette_morph_ros)
    cmake_parse_arguments(ARG "" "" "NEEDS" ${ARGN})
    add_dependencies(${name} ${ARG_NEEDS})
  endfunction()
  marionette_rostest(test_morph_action test/morph_action.test test/ros/test_morph_action.cpp
    NEEDS morph_server marionette_controller)
  marionette_rostest(test_goal_policy test/goal_policy.test test/ros/test_goal_policy.cpp NEEDS morph_server)
  marionette_rostest(test_soak test/soak.test test/ros/test_soak.cpp NEEDS morph_server)
  # The soak program (by hand: rosrun marionette_morph soak_morph_server --goals 500).
  add_executable(soak_morph_server test/soak/soak_main.cpp)
  target_link_libraries(soak_morph_server marionette_morph_ros)
  marionette_rostest(test_bag_playback test/bag_playback.test test/ros/test_bag_playback.cpp
    NEEDS morph_server marionette_controller)
  target_compile_definitions(test_bag_playback PRIVATE
    MORPH_SERVER_EXECUTABLE="$<TARGET_FILE:morph_server>"
    MARIONETTE_CONTROLLER_EXECUTABLE="$<TARGET_FILE:marionette_controller>")
  marionette_rostest(test_client test/client.test test/ros/test_client.cpp NEEDS morph_server morph_client)
  target_compile_definitions(test_client PRIVATE MORPH_CLIENT_EXECUTABLE="$<TARGET_FILE:morph_client>")
  marionette_rostest(test_puppet_stream test/puppet_stream.test test/ros/test_puppet_stream.cpp
    NEEDS morph_server marionette_controller)
  marionette_rostest(test_rviz_screenshot test/rviz_screenshot.test test/ros/test_rviz_screenshot.cpp
    NEEDS morph_server marionette_controller morph_client)
  target_compile_definitions(test_rviz_screenshot PRIVATE SCREENSHOT_PATH="${PROJECT_BINARY_DIR}/rviz_demo.png")
endif()
