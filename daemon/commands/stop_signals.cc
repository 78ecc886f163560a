#include "daemon/commands/stop_signals.h"

#include <pthread.h>

#include <csignal>

#include <glog/logging.h>

namespace touchdown {

StopSignals::StopSignals(std::string who, std::string doing) {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  waiter_ = std::thread([this, set, who = std::move(who), doing = std::move(doing)] {
    int sig = 0;
    if (sigwait(&set, &sig) == 0 && !finished_.load()) {
      LOG(WARNING) << who << ": " << (sig == SIGINT ? "SIGINT" : "SIGTERM") << ": " << doing;
    }
    stop_.store(true);
  });
}

StopSignals::~StopSignals() {
  finished_.store(true);
  stop_.store(true);
  pthread_kill(waiter_.native_handle(), SIGTERM);  // wakes the waiter when no signal came (blocked: only sigwait sees it)
  waiter_.join();
}

}  // namespace touchdown
