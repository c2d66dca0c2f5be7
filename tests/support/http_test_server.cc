#include "http_test_server.h"

#include <algorithm>
#include <arpa/inet.h>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <netinet/in.h>
#include <poll.h>
#include <stdexcept>
#include <sys/socket.h>
#include <unistd.h>

namespace woc::testing {
namespace {

double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

const char* ReasonPhrase(int status) {
  switch (status) {
    case 200:
      return "OK";
    case 206:
      return "Partial Content";
    case 301:
      return "Moved Permanently";
    case 302:
      return "Found";
    case 307:
      return "Temporary Redirect";
    case 404:
      return "Not Found";
    case 410:
      return "Gone";
    case 416:
      return "Range Not Satisfiable";
    case 429:
      return "Too Many Requests";
    case 500:
      return "Internal Server Error";
    case 503:
      return "Service Unavailable";
    default:
      return "Status";
  }
}

std::string Lower(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

}  // namespace

HttpResponse HttpResponse::Ok(std::string body, std::string content_type) {
  HttpResponse response;
  response.body = std::move(body);
  response.headers.emplace_back("Content-Type", std::move(content_type));
  return response;
}

HttpResponse HttpResponse::File(const HttpRequest& request, const std::string& body) {
  const auto range = request.headers.find("range");
  constexpr char kPrefix[] = "bytes=";
  if (range == request.headers.end() || range->second.rfind(kPrefix, 0) != 0) {
    return Ok(body, "application/octet-stream");
  }
  const size_t from = std::stoul(range->second.substr(sizeof(kPrefix) - 1));
  const std::string total = std::to_string(body.size());
  if (from >= body.size()) {
    HttpResponse response = Status(416);
    response.headers.emplace_back("Content-Range", "bytes */" + total);
    return response;
  }
  HttpResponse response = Ok(body.substr(from), "application/octet-stream");
  response.status = 206;
  response.headers.emplace_back(
      "Content-Range",
      "bytes " + std::to_string(from) + "-" + std::to_string(body.size() - 1) + "/" + total);
  return response;
}

HttpResponse HttpResponse::Status(int status, std::string body) {
  HttpResponse response;
  response.status = status;
  response.body = std::move(body);
  response.headers.emplace_back("Content-Type", "text/html");
  return response;
}

HttpResponse HttpResponse::Redirect(int status, std::string location) {
  HttpResponse response;
  response.status = status;
  response.headers.emplace_back("Location", std::move(location));
  response.body = "moved";
  return response;
}

HttpTestServer::HttpTestServer() {
  ::setenv("no_proxy", "127.0.0.1,localhost", 1);
  ::setenv("NO_PROXY", "127.0.0.1,localhost", 1);
  listener_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listener_ < 0) throw std::runtime_error("socket() failed");
  const int one = 1;
  ::setsockopt(listener_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  if (::bind(listener_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0 ||
      ::listen(listener_, 128) != 0) {
    ::close(listener_);
    throw std::runtime_error("cannot listen on 127.0.0.1");
  }
  socklen_t length = sizeof(address);
  ::getsockname(listener_, reinterpret_cast<sockaddr*>(&address), &length);
  port_ = ntohs(address.sin_port);
  acceptor_ = std::thread([this] { AcceptLoop(); });
}

HttpTestServer::~HttpTestServer() {
  stopping_ = true;
  acceptor_.join();
  std::vector<std::thread> workers;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    workers.swap(workers_);
  }
  for (std::thread& worker : workers) worker.join();
  ::close(listener_);
}

void HttpTestServer::Route(const std::string& path, Handler handler) {
  std::lock_guard<std::mutex> lock(mutex_);
  routes_[path] = std::move(handler);
}

void HttpTestServer::Route(const std::string& path, HttpResponse response) {
  Route(path, [response](const HttpRequest&, int) { return response; });
}

void HttpTestServer::RouteSequence(const std::string& path, std::vector<HttpResponse> responses) {
  Route(path, [responses](const HttpRequest&, int calls) {
    return responses[std::min<size_t>(static_cast<size_t>(calls), responses.size() - 1)];
  });
}

std::string HttpTestServer::Url(const std::string& path) const {
  return "http://127.0.0.1:" + std::to_string(port_) + path;
}

int HttpTestServer::Requests(const std::string& path) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = counts_.find(path);
  return it == counts_.end() ? 0 : it->second;
}

int HttpTestServer::TotalRequests() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(log_.size());
}

std::vector<HttpRequest> HttpTestServer::Log() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return log_;
}

void HttpTestServer::ResetCounts() {
  std::lock_guard<std::mutex> lock(mutex_);
  counts_.clear();
  log_.clear();
}

void HttpTestServer::AcceptLoop() {
  while (!stopping_) {
    pollfd poll_fd{listener_, POLLIN, 0};
    if (::poll(&poll_fd, 1, 50) <= 0) continue;
    const int connection = ::accept4(listener_, nullptr, nullptr, SOCK_CLOEXEC);
    if (connection < 0) continue;
    std::lock_guard<std::mutex> lock(mutex_);
    workers_.emplace_back([this, connection] { Serve(connection); });
  }
}

bool HttpTestServer::Sleep(double seconds) {
  const double end = Now() + seconds;
  while (!stopping_) {
    const double left = end - Now();
    if (left <= 0) return true;
    std::this_thread::sleep_for(std::chrono::duration<double>(std::min(left, 0.02)));
  }
  return false;
}

bool HttpTestServer::SendAll(int connection, const char* data, size_t size) {
  while (size > 0) {
    const ssize_t sent = ::send(connection, data, size, MSG_NOSIGNAL);
    if (sent <= 0) return false;
    data += sent;
    size -= static_cast<size_t>(sent);
  }
  return true;
}

void HttpTestServer::Serve(int connection) {
  std::string request_text;
  const double deadline = Now() + 5;
  while (request_text.find("\r\n\r\n") == std::string::npos && !stopping_ && Now() < deadline) {
    pollfd poll_fd{connection, POLLIN, 0};
    if (::poll(&poll_fd, 1, 20) <= 0) continue;
    char buffer[4096];
    const ssize_t got = ::recv(connection, buffer, sizeof(buffer), 0);
    if (got <= 0) break;
    request_text.append(buffer, static_cast<size_t>(got));
  }
  const auto header_end = request_text.find("\r\n\r\n");
  if (header_end == std::string::npos) {
    ::close(connection);
    return;
  }
  HttpRequest request;
  size_t line_end = request_text.find("\r\n");
  const std::string request_line = request_text.substr(0, line_end);
  const auto space1 = request_line.find(' ');
  const auto space2 = request_line.find(' ', space1 + 1);
  request.method = request_line.substr(0, space1);
  request.target = request_line.substr(space1 + 1, space2 - space1 - 1);
  request.path = request.target.substr(0, request.target.find('?'));
  size_t at = line_end + 2;
  while (at < header_end) {
    line_end = request_text.find("\r\n", at);
    const std::string line = request_text.substr(at, line_end - at);
    const auto colon = line.find(':');
    if (colon != std::string::npos) {
      std::string value = line.substr(colon + 1);
      value.erase(0, value.find_first_not_of(' '));
      request.headers[Lower(line.substr(0, colon))] = value;
    }
    at = line_end + 2;
  }
  Handler handler;
  int previous = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    previous = counts_[request.path]++;
    log_.push_back(request);
    const auto it = routes_.find(request.path);
    if (it != routes_.end()) handler = it->second;
  }
  const HttpResponse response =
      handler ? handler(request, previous) : HttpResponse::Status(404, "<html>not found</html>");
  if (response.close_without_response) {
    // Linger 0 turns the close into a reset, as a crashing server or a middlebox does.
    const linger no_linger{1, 0};
    ::setsockopt(connection, SOL_SOCKET, SO_LINGER, &no_linger, sizeof(no_linger));
    ::close(connection);
    return;
  }
  if (response.delay_seconds > 0 && !Sleep(response.delay_seconds)) {
    ::close(connection);
    return;
  }
  std::string head =
      "HTTP/1.1 " + std::to_string(response.status) + " " + ReasonPhrase(response.status) + "\r\n";
  for (const auto& [name, value] : response.headers) head += name + ": " + value + "\r\n";
  if (response.send_content_length) {
    const long long length = response.content_length >= 0
                                 ? response.content_length
                                 : static_cast<long long>(response.body.size());
    head += "Content-Length: " + std::to_string(length) + "\r\n";
  }
  head += "Connection: close\r\n\r\n";
  bool ok = SendAll(connection, head.data(), head.size());
  size_t limit = response.body.size();
  if (response.stall_after_bytes >= 0) {
    limit = std::min(limit, static_cast<size_t>(response.stall_after_bytes));
  }
  const size_t chunk = std::max<size_t>(1, response.chunk_bytes);
  for (size_t sent = 0; ok && sent < limit; sent += chunk) {
    if (sent > 0 && response.chunk_interval_seconds > 0 &&
        !Sleep(response.chunk_interval_seconds)) {
      ok = false;
      break;
    }
    ok = SendAll(connection, response.body.data() + sent, std::min(chunk, limit - sent));
  }
  if (ok && response.stall_after_bytes >= 0) {
    // Hang until the client gives up (it closes) or the server stops.
    while (!stopping_) {
      pollfd poll_fd{connection, POLLIN, 0};
      if (::poll(&poll_fd, 1, 20) > 0) {
        char buffer[256];
        if (::recv(connection, buffer, sizeof(buffer), 0) <= 0) break;
      }
    }
  }
  ::shutdown(connection, SHUT_WR);
  ::close(connection);
}

}  // namespace woc::testing
