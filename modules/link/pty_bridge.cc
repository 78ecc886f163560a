#include "modules/link/pty_bridge.h"

#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

namespace touchdown::link {
namespace {

std::string Errno(const std::string& what) { return what + ": " + std::strerror(errno); }

// What `path` links to when it is a symbolic link ("" otherwise).
std::string LinkTarget(const std::string& path) {
  char buf[512];
  const ssize_t n = readlink(path.c_str(), buf, sizeof buf - 1);
  return n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string();
}

// The bridge replaces only what a bridge leaves: nothing, or a symbolic
// link to a pseudo-terminal (a stale one from a killed bridge). A regular
// file, a directory or a device at the path is someone's, and is refused.
Status CheckReplaceable(const std::string& path) {
  struct stat st {};
  if (lstat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) return Status::Ok();
    return Status::Error(Errno("pty bridge: " + path));
  }
  if (S_ISLNK(st.st_mode) && LinkTarget(path).rfind("/dev/pts/", 0) == 0) return Status::Ok();
  return Status::Error("pty bridge: " + path + " exists and is not a pseudo-terminal link; refusing to replace it");
}

}  // namespace

PtyBridge::PtyBridge(std::string path_a, std::string path_b) : paths_{std::move(path_a), std::move(path_b)} {}

PtyBridge::~PtyBridge() { Stop(); }

Status PtyBridge::Start() {
  if (running()) return Status::Ok();
  for (int s = 0; s < 2; ++s) {
    master_[s] = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (master_[s] < 0 || grantpt(master_[s]) != 0 || unlockpt(master_[s]) != 0) {
      const Status e = Status::Error(Errno("pty bridge: cannot create a pseudo-terminal"));
      CloseAll();
      return e;
    }
    char name[128];
    if (ptsname_r(master_[s], name, sizeof name) != 0) {
      CloseAll();
      return Status::Error(Errno("pty bridge: ptsname"));
    }
    slave_keep_[s] = open(name, O_RDWR | O_NOCTTY);
    termios t{};
    if (slave_keep_[s] < 0 || tcgetattr(slave_keep_[s], &t) != 0) {
      CloseAll();
      return Status::Error(Errno(std::string("pty bridge: cannot open ") + name));
    }
    cfmakeraw(&t);  // no echo, no line discipline: a byte is a byte
    tcsetattr(slave_keep_[s], TCSANOW, &t);
    if (const Status c = CheckReplaceable(paths_[s]); !c.ok()) {
      CloseAll();
      return c;
    }
    unlink(paths_[s].c_str());
    if (symlink(name, paths_[s].c_str()) != 0) {
      const Status e = Status::Error(Errno("pty bridge: cannot link " + paths_[s]));
      CloseAll();
      return e;
    }
    pts_[s] = name;
  }
  if (pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) {
    CloseAll();
    return Status::Error(Errno("pty bridge: pipe"));
  }
  thread_ = std::thread([this] { Loop(); });
  return Status::Ok();
}

void PtyBridge::Stop() {
  if (thread_.joinable()) {
    const char c = 'x';
    (void)!write(wake_[1], &c, 1);
    thread_.join();
  }
  CloseAll();
}

void PtyBridge::CloseAll() {
  std::lock_guard<std::mutex> lock(write_mutex_);
  for (int s = 0; s < 2; ++s) {
    if (master_[s] >= 0) {
      if (!pts_[s].empty() && LinkTarget(paths_[s]) == pts_[s]) unlink(paths_[s].c_str());  // only our own link
      pts_[s].clear();
      close(master_[s]);  // clients' descriptors on the slave now read EOF/EIO
    }
    if (slave_keep_[s] >= 0) close(slave_keep_[s]);
    if (wake_[s] >= 0) close(wake_[s]);
    master_[s] = slave_keep_[s] = wake_[s] = -1;
  }
}

void PtyBridge::Inject(int side, const std::vector<uint8_t>& bytes) {
  std::lock_guard<std::mutex> lock(write_mutex_);
  if (master_[side] < 0) return;
  // What side s reads is what is written to its master.
  const ssize_t w = write(master_[side], bytes.data(), bytes.size());
  if (w < static_cast<ssize_t>(bytes.size())) dropped_ += bytes.size() - static_cast<size_t>(std::max<ssize_t>(w, 0));
}

void PtyBridge::Loop() {
  uint8_t buf[4096];
  for (;;) {
    pollfd fds[3] = {{master_[0], POLLIN, 0}, {master_[1], POLLIN, 0}, {wake_[0], POLLIN, 0}};
    if (poll(fds, 3, 200) < 0 && errno != EINTR) return;
    if (fds[2].revents) return;
    for (int s = 0; s < 2; ++s) {
      if (!(fds[s].revents & POLLIN)) continue;
      const ssize_t n = read(master_[s], buf, sizeof buf);  // what side s wrote ...
      if (n <= 0) continue;
      std::lock_guard<std::mutex> lock(write_mutex_);
      const ssize_t w = write(master_[1 - s], buf, static_cast<size_t>(n));  // ... side 1-s reads
      const size_t ok = static_cast<size_t>(std::max<ssize_t>(w, 0));
      forwarded_ += ok;
      dropped_ += static_cast<size_t>(n) - ok;
    }
  }
}

}  // namespace touchdown::link
