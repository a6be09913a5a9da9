#include "marionette_morph/ros/master_reconnect.hpp"

#include <ros/connection_manager.h>
#include <ros/network.h>
#include <xmlrpcpp/XmlRpcClient.h>
#include <ros/xmlrpc_manager.h>

#include <algorithm>

namespace marionette_morph {

namespace {
/// The master's /run_id, asked over XML-RPC (not the parameter cache); "" if unreachable.
std::string masterRunId() {
  XmlRpc::XmlRpcValue request, response, payload;
  request[0] = ros::this_node::getName();
  request[1] = "/run_id";
  if (!ros::master::execute("getParam", request, response, payload, false)) return "";
  return payload.getType() == XmlRpc::XmlRpcValue::TypeString ? static_cast<std::string>(payload) : "";
}

bool masterCall(const std::string& method, const std::string& name, const std::string& second,
                const std::string& third, XmlRpc::XmlRpcValue* answer = nullptr) {
  XmlRpc::XmlRpcValue request, response, payload;
  request[0] = ros::this_node::getName();
  request[1] = name;
  request[2] = second;
  request[3] = third;
  const bool ok = ros::master::execute(method, request, response, payload, false);
  if (answer) *answer = payload;
  return ok;
}

/// A call to this process's own slave API (what the master and other nodes call): the
/// topic manager's lists and updates are reached through it. The payload, or an
/// invalid value if the call failed.
XmlRpc::XmlRpcValue ownApi(const std::string& method, XmlRpc::XmlRpcValue args) {
  std::string host;
  uint32_t port = 0;
  XmlRpc::XmlRpcValue answer;
  if (!ros::network::splitURI(ros::XMLRPCManager::instance()->getServerURI(), host, port)) return {};
  XmlRpc::XmlRpcClient client(host.c_str(), static_cast<int>(port), "/");
  if (!client.execute(method.c_str(), args, answer) || answer.getType() != XmlRpc::XmlRpcValue::TypeArray ||
      answer.size() < 3 || static_cast<int>(answer[0]) != 1)
    return {};
  return answer[2];
}

XmlRpc::XmlRpcValue ownApi(const std::string& method) {
  XmlRpc::XmlRpcValue args;
  args[0] = ros::this_node::getName();
  return ownApi(method, args);
}

/// The XML-RPC URIs of the publishers this process's subscription to `topic` is
/// connected to (from its bus information: inbound links name their publisher's URI).
std::vector<std::string> connectedPublishers(const std::string& topic) {
  XmlRpc::XmlRpcValue info = ownApi("getBusInfo");
  std::vector<std::string> uris;
  if (info.getType() != XmlRpc::XmlRpcValue::TypeArray) return uris;
  for (int i = 0; i < info.size(); ++i)
    if (info[i].size() >= 5 && static_cast<std::string>(info[i][2]) == "i" &&
        static_cast<std::string>(info[i][4]) == topic)
      uris.push_back(info[i][1]);
  return uris;
}
}  // namespace

MasterReconnect::MasterReconnect(ros::NodeHandle nh, std::vector<std::string> services, double period)
    : nh_(nh), services_(std::move(services)), run_id_(masterRunId()) {
  timer_ = nh_.createWallTimer(ros::WallDuration(period), &MasterReconnect::check, this);
}

void MasterReconnect::check(const ros::WallTimerEvent&) {
  if (!ros::master::check()) {
    if (!away_) ROS_WARN("%s: the ROS master is away; the node goes on and registers again when it is back",
                         ros::this_node::getName().c_str());
    away_ = true;
    return;
  }
  const std::string run_id = masterRunId();
  if (!away_ && run_id == run_id_) return;
  if (!registerAgain()) return;  // tried again at the next check
  ROS_INFO("%s: registered again with the ROS master (run_id %s)", ros::this_node::getName().c_str(),
           run_id.c_str());
  run_id_ = run_id;
  away_ = false;
  ++reconnections_;
}

bool MasterReconnect::registerAgain() {
  const std::string api = ros::XMLRPCManager::instance()->getServerURI();
  XmlRpc::XmlRpcValue publications = ownApi("getPublications"), subscriptions = ownApi("getSubscriptions");
  if (publications.getType() != XmlRpc::XmlRpcValue::TypeArray ||
      subscriptions.getType() != XmlRpc::XmlRpcValue::TypeArray)
    return false;
  bool ok = true;
  for (int i = 0; i < publications.size(); ++i)
    ok &= masterCall("registerPublisher", publications[i][0], publications[i][1], api);
  // The publishers the master names (nodes that registered with it before this one
  // did) are connected to, beside the live connections, which stay: a node that does
  // not register again is still a publisher.
  for (int i = 0; i < subscriptions.size(); ++i) {
    const std::string topic = subscriptions[i][0];
    XmlRpc::XmlRpcValue publishers;
    if (!masterCall("registerSubscriber", topic, subscriptions[i][1], api, &publishers)) {
      ok = false;
      continue;
    }
    std::vector<std::string> uris = connectedPublishers(topic);
    for (int k = 0; k < publishers.size(); ++k) {
      const std::string uri = publishers[k];
      if (std::find(uris.begin(), uris.end(), uri) == uris.end()) uris.push_back(uri);
    }
    XmlRpc::XmlRpcValue args, list;
    list.setSize(static_cast<int>(uris.size()));
    for (size_t k = 0; k < uris.size(); ++k) list[static_cast<int>(k)] = uris[k];
    args[0] = std::string("/master");
    args[1] = topic;
    args[2] = list;
    ownApi("publisherUpdate", args);
  }
  const std::string service_api = "rosrpc://" + ros::network::getHost() + ":" +
                                  std::to_string(ros::ConnectionManager::instance()->getTCPPort());
  for (const std::string& service : services_) ok &= masterCall("registerService", service, service_api, api);
  return ok;
}

}  // namespace marionette_morph
