// A small HTTP/1.1 server on 127.0.0.1 for tests of downloading: started by the test itself,
// serving from a route table, with the faults real hosts have (slow, stalled, truncated, wrong
// status, redirect loops, dropped connections). One thread per connection; every answer closes
// the connection. Nothing leaves the machine.
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace woc::testing {

struct HttpRequest {
  std::string method;
  std::string path;                            // Without the query.
  std::string target;                          // As sent, with the query.
  std::map<std::string, std::string> headers;  // Names in lower case.
};

struct HttpResponse {
  int status = 200;
  std::vector<std::pair<std::string, std::string>> headers;  // e.g. {"Content-Type", "image/png"}.
  std::string body;
  long long content_length = -1;      // Announced length; -1 = body.size(). Larger = truncated.
  bool send_content_length = true;    // False: no Content-Length, the end of the body is the close.
  double delay_seconds = 0;           // Wait before the status line.
  long long stall_after_bytes = -1;   // >= 0: send that much of the body, then hang until stopped.
  size_t chunk_bytes = 16384;         // Body is sent in pieces of this size...
  double chunk_interval_seconds = 0;  // ...with this pause between them (a slow trickle).
  bool close_without_response = false;  // Read the request, then close (a reset connection).

  static HttpResponse Ok(std::string body, std::string content_type);
  // `body` served as a file: "Range: bytes=N-" gets 206 with the rest and a Content-Range, or 416
  // when N is at or past the end; a request without a range gets 200 with the whole body.
  static HttpResponse File(const HttpRequest& request, const std::string& body);
  static HttpResponse Status(int status, std::string body = {});
  static HttpResponse Redirect(int status, std::string location);
};

class HttpTestServer {
 public:
  // Handler for a path: gets the request and how many times the path was asked for before.
  using Handler = std::function<HttpResponse(const HttpRequest& request, int previous_calls)>;

  // Listens on 127.0.0.1, a free port. Sets no_proxy / NO_PROXY to the loopback names for the
  // process (and the commands it starts), so a proxy from the environment never sees the tests'
  // requests.
  HttpTestServer();
  ~HttpTestServer();  // Stops, ending stalled answers, and joins every thread.
  HttpTestServer(const HttpTestServer&) = delete;
  HttpTestServer& operator=(const HttpTestServer&) = delete;

  void Route(const std::string& path, Handler handler);
  void Route(const std::string& path, HttpResponse response);  // Always the same answer.
  // The n-th request gets responses[n]; later ones the last.
  void RouteSequence(const std::string& path, std::vector<HttpResponse> responses);

  int port() const { return port_; }
  std::string Url(const std::string& path) const;  // "http://127.0.0.1:PORT" + path.

  int Requests(const std::string& path) const;  // Requests for the path so far.
  int TotalRequests() const;
  std::vector<HttpRequest> Log() const;  // Every request so far, in arrival order.
  void ResetCounts();

 private:
  void AcceptLoop();
  void Serve(int connection);
  bool SendAll(int connection, const char* data, size_t size);
  bool Sleep(double seconds);  // False when stopping.

  int listener_ = -1;
  int port_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread acceptor_;
  mutable std::mutex mutex_;
  std::vector<std::thread> workers_;
  std::map<std::string, Handler> routes_;
  std::map<std::string, int> counts_;
  std::vector<HttpRequest> log_;
};

}  // namespace woc::testing
