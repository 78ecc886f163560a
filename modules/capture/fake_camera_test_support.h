#pragma once
// Tests only: Aravis's fake GigE Vision camera (`arv-fake-gv-camera-0.8`,
// Debian aravis-tools) on 127.0.0.1 as a child process, killed when the
// object goes out of scope. One at a time (ctest RESOURCE_LOCK
// fake_gige_camera): it binds the GVCP port.

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <string>
#include <vector>

namespace touchdown::capture {

constexpr const char* kFakeCamera = "/usr/bin/arv-fake-gv-camera-0.8";

class FakeCamera {
 public:
  explicit FakeCamera(int lost_per_thousand = 0) : lost_(lost_per_thousand) { Start(); }
  ~FakeCamera() { Kill(); }
  FakeCamera(const FakeCamera&) = delete;
  FakeCamera& operator=(const FakeCamera&) = delete;
  void Start() {
    pid_ = fork();
    if (pid_ == 0) {
      const std::string r = std::to_string(lost_);
      std::vector<const char*> argv = {kFakeCamera, "-i", "127.0.0.1"};
      if (lost_ > 0) argv.insert(argv.end(), {"-r", r.c_str()});
      argv.push_back(nullptr);
      execv(kFakeCamera, const_cast<char* const*>(argv.data()));
      _exit(127);
    }
  }
  void Kill() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    pid_ = -1;
  }

 private:
  int lost_;
  pid_t pid_ = -1;
};

}  // namespace touchdown::capture
