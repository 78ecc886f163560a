#include "daemon/monitor/monitor.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/resource.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <thread>
#include <vector>
#include <string>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <gtest/gtest.h>

namespace touchdown {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
using tcp = boost::asio::ip::tcp;

struct Reply {
  int status = 0;
  std::string body, type;
};

Reply Request(int port, http::verb verb, const std::string& target, const std::string& body = "", const std::string& auth = "") {
  boost::asio::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  if (!auth.empty()) req.set(http::field::authorization, auth);
  req.body() = body;
  req.prepare_payload();
  http::write(s, req);
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  beast::error_code ec;
  http::read(s, buf, res, ec);
  return {static_cast<int>(res.result_int()), res.body(), std::string(res[http::field::content_type])};
}

struct MonitorTest : ::testing::Test {
  void SetUp() override {
    MonitorOptions o;
    o.port = 0;
    o.token = "s3cret";
    o.max_commands_per_s = 0.5;
    MonitorProvider p;
    p.status_json = [] { return std::string("{\"phase\": \"hold-for-approval\"}"); };
    p.candidates_json = [] { return std::string("[{\"east_m\": 1, \"north_m\": 2, \"score\": 0.1, \"slope_deg\": 1}]"); };
    p.map_png = [] { return std::vector<uint8_t>{0x89, 'P', 'N', 'G'}; };
    p.operator_command = [this](const std::string& c) {
      last = c;
      ++commands;
      return Status::Ok();
    };
    monitor = std::make_unique<Monitor>(o, p);
    ASSERT_TRUE(monitor->Start().ok());
  }
  std::unique_ptr<Monitor> monitor;
  std::string last;
  std::atomic<int> commands{0};
};

TEST_F(MonitorTest, PageStatusCandidatesAndMap) {
  const Reply page = Request(monitor->port(), http::verb::get, "/");
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(page.body.find("Approve landing"), std::string::npos);
  EXPECT_NE(page.type.find("text/html"), std::string::npos);
  const Reply s = Request(monitor->port(), http::verb::get, "/api/status");
  EXPECT_EQ(s.status, 200);
  EXPECT_EQ(s.body, "{\"phase\": \"hold-for-approval\"}");
  EXPECT_EQ(Request(monitor->port(), http::verb::get, "/api/candidates").status, 200);
  const Reply m = Request(monitor->port(), http::verb::get, "/map.png?123");
  EXPECT_EQ(m.status, 200);
  EXPECT_EQ(m.type, "image/png");
  EXPECT_EQ(Request(monitor->port(), http::verb::get, "/etc/passwd").status, 404);
  EXPECT_EQ(Request(monitor->port(), http::verb::delete_, "/api/status").status, 405);
  EXPECT_EQ(Request(monitor->port(), http::verb::get, "/api/operator").status, 405);
}

TEST_F(MonitorTest, OperatorActionsNeedTheTokenAWellFormedBodyAndAreRateLimited) {
  const int port = monitor->port();
  const std::string good = "{\"command\": \"approve\"}";
  EXPECT_EQ(Request(port, http::verb::post, "/api/operator", good).status, 401);
  EXPECT_EQ(Request(port, http::verb::post, "/api/operator", good, "Bearer wrong").status, 401);
  EXPECT_EQ(Request(port, http::verb::post, "/api/operator", good, "Basic s3cret").status, 401);
  EXPECT_EQ(commands.load(), 0);
  const Reply ok = Request(port, http::verb::post, "/api/operator", good, "Bearer s3cret");
  EXPECT_EQ(ok.status, 200) << ok.body;
  EXPECT_EQ(last, "approve");
  const Reply bad = Request(port, http::verb::post, "/api/operator", "{\"command\": \"land now\"}", "Bearer s3cret");
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("got 'land now'"), std::string::npos) << bad.body;
  EXPECT_EQ(Request(port, http::verb::post, "/api/operator", "[1, 2", "Bearer s3cret").status, 400);
  // Burst of 3 at 0.5/s: the next one is refused.
  EXPECT_EQ(Request(port, http::verb::post, "/api/operator", good, "Bearer s3cret").status, 429);
  EXPECT_EQ(commands.load(), 1);
  EXPECT_EQ(Request(port, http::verb::post, "/api/operator", std::string(20000, 'x'), "Bearer s3cret").status, 413);
}

// Raw bytes to the monitor, its raw reply (the connection closes after one).
std::string RawExchange(int port, const std::string& bytes) {
  boost::asio::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  boost::asio::write(s, boost::asio::buffer(bytes));
  std::string out;
  beast::error_code ec;
  char buf[4096];
  for (;;) {
    const size_t n = s.read_some(boost::asio::buffer(buf), ec);
    if (ec) break;
    out.append(buf, n);
  }
  return out;
}

// Issue 25: malformed framing (Content-Length -1, overflowing, duplicated)
// got the connection closed with no reply; error bodies carried invalid
// JSON escapes (\x85) from the YAML emitter.
TEST_F(MonitorTest, MalformedFramingGets400AndEveryErrorBodyIsJson) {
  const int port = monitor->port();
  for (const char* cl : {"-1", "99999999999999999999999", "5\r\nContent-Length: 7"}) {
    const std::string reply = RawExchange(port, std::string("POST /api/operator HTTP/1.1\r\nHost: x\r\nContent-Length: ") + cl +
                                                     "\r\n\r\n{\"command\": \"approve\"}");
    EXPECT_EQ(reply.rfind("HTTP/1.1 400", 0), 0u) << cl << ": " << reply;
    EXPECT_NE(reply.find("{\"error\":\"malformed HTTP request"), std::string::npos) << reply;
  }
  EXPECT_EQ(commands.load(), 0);
  // A command with bytes that are not UTF-8: the error body is still valid JSON.
  const Reply bad = Request(port, http::verb::post, "/api/operator", "{\"command\": \"\x85\xff\"}", "Bearer s3cret");
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(bad.body.find("\\x85"), std::string::npos) << bad.body;
  const Reply nf = Request(port, http::verb::get, "/no/\"such\"");
  EXPECT_EQ(nf.status, 404);
  EXPECT_NE(nf.body.find("\\\"such\\\""), std::string::npos) << nf.body;  // quotes escaped
}

// Out of descriptors, accept fails at once; the monitor sheds the waiting
// connection (the client sees it closed, not a hang), backs off, and serves
// again once descriptors are free.
TEST_F(MonitorTest, OutOfFileDescriptorsShedsConnectionsAndRecovers) {
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_NOFILE, &old), 0);
  int open_now = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator("/proc/self/fd")) ++open_now;
  // The client's socket first (plain POSIX, so nothing else needs a
  // descriptor later), then fill the table.
  const int client = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(client, 0);
  rlimit low = old;
  low.rlim_cur = static_cast<rlim_t>(open_now + 16);
  ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &low), 0);
  std::vector<int> filler;
  for (int fd; (fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC)) >= 0;) filler.push_back(fd);
  ASSERT_EQ(errno, EMFILE);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(monitor->port()));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(client, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)), 0);
  const std::string req = "GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  ASSERT_EQ(::send(client, req.data(), req.size(), MSG_NOSIGNAL), static_cast<ssize_t>(req.size()));
  // The monitor cannot accept it: shed, so the client sees the connection
  // end (EOF or reset) at once, not a reply and not a hang.
  pollfd pfd{client, POLLIN, 0};
  const int ready = ::poll(&pfd, 1, 3000);
  EXPECT_EQ(ready, 1) << "the waiting connection hung instead of being closed";
  char byte = 0;
  const ssize_t got = ready == 1 ? ::recv(client, &byte, 1, 0) : 1;
  EXPECT_LE(got, 0) << "served although out of descriptors";
  ::close(client);
  for (int fd : filler) ::close(fd);
  ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &old), 0);
  Reply ok;
  for (int i = 0; i < 40 && ok.status != 200; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    ok = Request(monitor->port(), http::verb::get, "/api/status");
  }
  EXPECT_EQ(ok.status, 200) << "served again once descriptors are free";
  EXPECT_NE(ok.body.find("hold-for-approval"), std::string::npos);
}

TEST(MonitorOptions, BadBindAndPortAreNamed) {
  MonitorOptions r;
  r.bind = "0.0.0.0";
  EXPECT_NE(r.Validate().message().find("monitor.allow_remote"), std::string::npos) << r.Validate().message();
  r.allow_remote = true;
  EXPECT_TRUE(r.Validate().ok());
  MonitorOptions o;
  o.bind = "localhost:80";
  EXPECT_NE(o.Validate().message().find("monitor.bind"), std::string::npos);
  o = MonitorOptions();
  o.port = 70000;
  EXPECT_NE(o.Validate().message().find("monitor.port"), std::string::npos);
  // A port already taken: the error names the address.
  MonitorOptions a;
  a.port = 0;
  Monitor m1(a, {});
  ASSERT_TRUE(m1.Start().ok());
  MonitorOptions b;
  b.port = m1.port();
  Monitor m2(b, {});
  const Status s = m2.Start();
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("127.0.0.1:" + std::to_string(m1.port())), std::string::npos) << s.message();
}

}  // namespace
}  // namespace touchdown
