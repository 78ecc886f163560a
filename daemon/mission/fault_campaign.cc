#include "daemon/mission/fault_campaign.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>

#include <glog/logging.h>

#include "daemon/mission/report.h"
#include "modules/common/files.h"

namespace touchdown {
namespace {

using Kind = SimFault::Kind;

constexpr double kWatchS = 30;         // how long after a fault ends its recovery may take
constexpr double kHoldSlackS = 0.5;    // STATE loss: HOLD within state_hold_timeout_s plus this of the loss
constexpr double kResumeWithinS = 2.0; // ... the search again within this of STATE's return
constexpr double kAbortSlackS = 1.0;   // ABORT within this of state_abort_timeout_s
constexpr double kFloodWorstMs = 500;  // the monitor under a flood: every status probe within this
constexpr int kGarbagePerBadCrcFrame = 150;
// Of the sites certified before a frame fault, the share still certified after it.
// Without faults the map retires about 1 % of them over such a window as
// evidence accumulates; one black frame folded in used to retire all of them.
constexpr double kKeptShare = 0.95;
constexpr const char* kKept = ">= 95 % of the certified sites kept";

struct KindName {
  Kind kind;
  const char* name;
};
constexpr KindName kKinds[] = {{Kind::kCameraStall, "camera_stall"},   {Kind::kCorruptFrames, "corrupt_frames"},
                               {Kind::kGpsInsGap, "gpsins_gap"},       {Kind::kGpsJump, "gps_jump"},
                               {Kind::kStateLoss, "state_loss"},       {Kind::kLinkGarbage, "link_garbage"},
                               {Kind::kMonitorFlood, "monitor_flood"}};

bool HasDuration(Kind k) { return k != Kind::kCorruptFrames && k != Kind::kLinkGarbage; }
bool HasCount(Kind k) { return k == Kind::kCorruptFrames || k == Kind::kLinkGarbage || k == Kind::kMonitorFlood; }

std::string Fmt(double v, int digits = 1) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(digits) << v;
  return os.str();
}

bool Holding(planner::Phase p) { return p == planner::Phase::kStateLossHold; }

}  // namespace

const char* FaultKindName(Kind kind) {
  for (const auto& k : kKinds)
    if (k.kind == kind) return k.name;
  return "?";
}

StatusOr<Kind> ParseFaultKind(const std::string& name) {
  std::string all;
  for (const auto& k : kKinds) {
    if (name == k.name) return k.kind;
    all += std::string(all.empty() ? "" : "|") + k.name;
  }
  return Status::Error("must be " + all + ", got '" + name + "'");
}

Status ValidateFaults(const std::vector<SimFault>& faults) {
  double free_from = 0;
  for (size_t i = 0; i < faults.size(); ++i) {
    const SimFault& f = faults[i];
    const std::string at = "sim.faults[" + std::to_string(i) + "] (" + FaultKindName(f.kind) + ")";
    if (!(f.at_s >= 0 && f.at_s <= 1e5)) return Status::Error(at + ": at_s must be in [0, 100000]" + Got(f.at_s));
    if (HasDuration(f.kind) && !(f.duration_s > 0 && f.duration_s <= 600)) {
      return Status::Error(at + ": duration_s must be in (0, 600]" + Got(f.duration_s));
    }
    if (!HasDuration(f.kind) && f.duration_s != 0) return Status::Error(at + ": takes no duration_s (it is instantaneous)");
    const int max_count = f.kind == Kind::kLinkGarbage ? 1000000 : 1000;
    if (HasCount(f.kind) && !(f.count >= 1 && f.count <= max_count)) {
      return Status::Error(at + ": count must be in [1, " + std::to_string(max_count) + "]" + Got(f.count));
    }
    if (!HasCount(f.kind) && f.count != 0) return Status::Error(at + ": takes no count");
    if (f.kind == Kind::kGpsJump && !(f.offset_m > 0 && f.offset_m <= 10000)) {
      return Status::Error(at + ": offset_m must be in (0, 10000]" + Got(f.offset_m));
    }
    if (f.at_s < free_from) {
      return Status::Error(at + ": at_s " + Fmt(f.at_s) + " is before " + Fmt(free_from) +
                           " (faults in time order, each 10 s after the one before ends, so each outcome is its own)");
    }
    free_from = f.at_s + f.duration_s + 10;
  }
  return Status::Ok();
}

FaultCampaign::FaultCampaign(std::vector<SimFault> faults, FaultHooks hooks, double hold_timeout_s, double abort_timeout_s,
                             std::string out_dir)
    : hooks_(std::move(hooks)), hold_timeout_s_(hold_timeout_s), abort_timeout_s_(abort_timeout_s), out_dir_(std::move(out_dir)) {
  for (SimFault& f : faults) {
    Row r;
    r.fault = f;
    const std::string d = Fmt(f.duration_s);
    switch (f.kind) {
      case Kind::kCameraStall:
        r.expected = "no frame for " + d + " s; the planner flies on; mapping resumes within 30 s; " + kKept;
        break;
      case Kind::kCorruptFrames:
        r.expected = "each of " + std::to_string(f.count) + " frames skipped or refused, counted; mapping goes on; " + kKept;
        break;
      case Kind::kGpsInsGap:
        r.expected = "no GPS/INS for " + d + " s; the planner flies on; mapping resumes within 30 s; " + kKept;
        break;
      case Kind::kGpsJump:
        r.expected = "a " + Fmt(f.offset_m, 0) + " m STATE jump for " + d + " s rejected, never accepted; no abort; flying on within 2 s";
        break;
      case Kind::kStateLoss: {
        const std::string hold = "HOLD within " + Fmt(hold_timeout_s + kHoldSlackS) + " s; ";
        r.expected = f.duration_s < abort_timeout_s ? hold + "the search resumes within 2 s of STATE's return"
                                                    : hold + "ABORT " + Fmt(abort_timeout_s, 0) + " s after the loss (+-1 s)";
        break;
      }
      case Kind::kLinkGarbage:
        r.expected = std::to_string(f.count) + " garbage bytes and " + std::to_string(f.count / kGarbagePerBadCrcFrame) +
                     " bad-CRC STATE frames counted and dropped; no hold, no jump accepted";
        break;
      case Kind::kMonitorFlood:
        r.expected = std::to_string(f.count) + " idle connections for " + d + " s: every /api/status answered within " +
                     Fmt(kFloodWorstMs, 0) + " ms; no hold";
        break;
    }
    rows_.push_back(std::move(r));
  }
  if (!rows_.empty()) Save();
}

void FaultCampaign::Inject(Row& r, double now, const MissionProbe& p) {
  const SimFault& f = r.fault;
  r.state = Row::State::kActive;
  r.start = now;
  r.end = now + f.duration_s;
  r.before = p;
  r.phase_before = p.phase;
  if (hooks_.candidates) r.candidates_before = hooks_.candidates();
  LOG(WARNING) << "fault: injecting " << FaultKindName(f.kind) << " at mission " << Fmt(f.at_s) << " s (" << r.expected << ")";
  switch (f.kind) {
    case Kind::kCameraStall: hooks_.stall_camera(r.end); break;
    case Kind::kCorruptFrames: hooks_.corrupt_frames(f.count); break;
    case Kind::kGpsInsGap: hooks_.withhold_gpsins(r.end); break;
    case Kind::kGpsJump: hooks_.state_offset(Eigen::Vector3d(f.offset_m, 0, 0)); break;
    case Kind::kStateLoss: hooks_.state_output(false); break;
    case Kind::kLinkGarbage: hooks_.link_garbage(f.count, f.count / kGarbagePerBadCrcFrame); break;
    case Kind::kMonitorFlood: r.flood = hooks_.monitor_flood(f.count, f.duration_s); break;
  }
}

void FaultCampaign::EndFault(Row& r, double now, const MissionProbe& p) {
  (void)now;
  if (r.fault.kind == Kind::kGpsJump) hooks_.state_offset(Eigen::Vector3d::Zero());
  if (r.fault.kind == Kind::kStateLoss) hooks_.state_output(true);
  r.at_end = p;
  r.state = Row::State::kWatching;
}

void FaultCampaign::Decide(Row& r, bool pass, const std::string& observed, double recover_s) {
  r.state = Row::State::kDone;
  r.pass = pass;
  r.observed = observed;
  r.recover_s = recover_s;
  const std::string line = std::string("fault: ") + FaultKindName(r.fault.kind) + " at " + Fmt(r.fault.at_s) + " s: " +
                           (pass ? "as expected: " : "NOT as expected: ") + observed;
  if (pass) {
    LOG(INFO) << line;
  } else {
    LOG(ERROR) << line;
  }
  Save();
}

std::pair<bool, std::string> FaultCampaign::SitesKept(const Row& r) const {
  std::vector<uint64_t> now = hooks_.candidates ? hooks_.candidates() : std::vector<uint64_t>{};
  std::sort(now.begin(), now.end());
  size_t kept = 0;
  for (uint64_t id : r.candidates_before) kept += std::binary_search(now.begin(), now.end(), id);
  const size_t n = r.candidates_before.size();
  return {kept >= kKeptShare * static_cast<double>(n),
          std::to_string(kept) + " of " + std::to_string(n) + " certified sites kept, " + std::to_string(now.size()) + " now"};
}

bool FaultCampaign::Judge(Row& r, double now, const MissionProbe& p, bool final_call) {
  const SimFault& f = r.fault;
  const double since_end = now - r.end;
  const bool late = final_call || since_end > kWatchS;
  const std::string holds = r.aborted ? "the planner ABORTED" : r.held ? "the planner held" : "";
  const int lost = p.frames_lost - r.before.frames_lost;
  switch (f.kind) {
    case Kind::kCameraStall:
    case Kind::kGpsInsGap: {
      if (!holds.empty()) {
        Decide(r, false, holds + " (" + std::string(FaultKindName(f.kind)) + " must not reach it)", -1);
        return true;
      }
      if (p.frames_mapped > r.at_end.frames_mapped) {
        const auto [kept, sites] = SitesKept(r);
        Decide(r, kept,
               "mapping resumed " + Fmt(since_end, 2) + " s after the end; " + std::to_string(lost) + " frames lost, " +
                   std::to_string(p.frames_flagged - r.before.frames_flagged) + " flagged; " + sites,
               since_end);
        return true;
      }
      if (late) {
        Decide(r, false, "no frame mapped in the " + Fmt(since_end) + " s after the end", -1);
        return true;
      }
      return false;
    }
    case Kind::kCorruptFrames: {
      if (!holds.empty()) {
        Decide(r, false, holds, -1);
        return true;
      }
      if (r.progress_at < 0 && lost >= f.count) {
        r.progress_at = now;
        r.mapped_mark = p.frames_mapped;
      }
      if (r.progress_at >= 0 && p.frames_mapped > r.mapped_mark) {
        const auto [kept, sites] = SitesKept(r);
        Decide(r, lost == f.count && kept,
               std::to_string(lost) + " frames skipped or refused; the next mapped " + Fmt(now - r.start, 2) + " s after the fault; " +
                   sites,
               now - r.start);
        return true;
      }
      if (late) {
        Decide(r, false,
               std::to_string(lost) + " of " + std::to_string(f.count) + " frames counted as skipped or refused" +
                   (r.progress_at >= 0 ? ", and no frame mapped after them" : ""),
               -1);
        return true;
      }
      return false;
    }
    case Kind::kGpsJump: {
      if (since_end < kResumeWithinS && !final_call) return false;
      const uint64_t rejected = p.jumps_rejected - r.before.jumps_rejected, accepted = p.jumps_accepted - r.before.jumps_accepted;
      const bool on = !Holding(p.phase) && !r.aborted;
      const double rec = r.held ? (r.resumed_at >= 0 ? r.resumed_at - r.end : -1) : 0;
      Decide(r, rejected >= 1 && accepted == 0 && on,
             std::to_string(rejected) + " fixes rejected as jumps, " + std::to_string(accepted) + " accepted; " +
                 (r.aborted ? "ABORTED" : r.held ? "held, then " + std::string(on ? "flew on" : "still holding") : "no hold"),
             rec);
      return true;
    }
    case Kind::kStateLoss: {
      const double hold_s = r.held ? r.hold_at - r.start : -1;
      const std::string hold_text = r.held ? "HOLD after " + Fmt(hold_s, 2) + " s" : "no HOLD";
      const bool hold_ok = r.held && hold_s <= hold_timeout_s_ + kHoldSlackS;
      if (f.duration_s < abort_timeout_s_) {
        if (r.aborted) {
          Decide(r, false, hold_text + ", then ABORT (the loss was shorter than the abort timeout)", -1);
          return true;
        }
        if (r.resumed_at >= 0) {
          const double rec = r.resumed_at - r.end;
          Decide(r, hold_ok && rec <= kResumeWithinS, hold_text + "; flying on " + Fmt(rec, 2) + " s after STATE returned", rec);
          return true;
        }
        if (late || since_end > 10) {
          Decide(r, false, hold_text + "; still holding " + Fmt(since_end) + " s after STATE returned", -1);
          return true;
        }
        return false;
      }
      if (r.aborted) {
        const double abort_s = r.abort_at - r.start;
        Decide(r, hold_ok && std::abs(abort_s - abort_timeout_s_) <= kAbortSlackS,
               hold_text + "; ABORT after " + Fmt(abort_s, 2) + " s", abort_s);
        return true;
      }
      if (late || since_end > 10) {
        Decide(r, false, hold_text + "; no ABORT " + Fmt(now - r.start) + " s after the loss", -1);
        return true;
      }
      return false;
    }
    case Kind::kLinkGarbage: {
      if (since_end < 2 && !final_call) return false;
      const uint64_t garbage = p.garbage_bytes - r.before.garbage_bytes, bad = p.bad_crc - r.before.bad_crc;
      const uint64_t accepted = p.jumps_accepted - r.before.jumps_accepted;
      const uint64_t want_bad = static_cast<uint64_t>(f.count / kGarbagePerBadCrcFrame);
      Decide(r, holds.empty() && accepted == 0 && garbage * 2 >= static_cast<uint64_t>(f.count) && bad >= want_bad,
             std::to_string(garbage) + " garbage bytes and " + std::to_string(bad) + " bad-CRC frames counted; " +
                 std::to_string(accepted) + " jumps accepted; " + (holds.empty() ? "no hold" : holds),
             0);
      return true;
    }
    case Kind::kMonitorFlood: {
      if (!r.flood.valid()) {
        Decide(r, false, "the flood did not start", -1);
        return true;
      }
      const auto wait = final_call ? std::chrono::seconds(10) : std::chrono::seconds(0);
      if (r.flood.wait_for(wait) != std::future_status::ready) {
        if (!late) return false;
        Decide(r, false, "the flood did not finish", -1);
        return true;
      }
      const FloodResult fr = r.flood.get();
      Decide(r, holds.empty() && fr.probes >= 3 && fr.failures == 0 && fr.worst_ms <= kFloodWorstMs,
             std::to_string(fr.connections) + " connections held; " + std::to_string(fr.probes) + " probes, " +
                 std::to_string(fr.failures) + " failed, median " + Fmt(fr.median_ms) + " ms, worst " + Fmt(fr.worst_ms) + " ms; " +
                 (holds.empty() ? "no hold" : holds),
             0);
      return true;
    }
  }
  return true;
}

void FaultCampaign::Tick(double t0, double now, const MissionProbe& p) {
  for (size_t i = 0; i < rows_.size(); ++i) {
    Row& r = rows_[i];
    if (r.state == Row::State::kPending) {
      if (now - t0 < r.fault.at_s) break;  // in time order: nothing later is due either
      // Each outcome is its own: whatever an earlier fault still watches is judged now.
      for (size_t k = 0; k < i; ++k)
        if (rows_[k].state == Row::State::kWatching) Judge(rows_[k], now, p, true);
      Inject(r, now, p);
    }
    if (r.state == Row::State::kDone) continue;
    if (Holding(p.phase) && !r.held) {
      r.held = true;
      r.hold_at = now;
    }
    if (p.phase == planner::Phase::kAbort && !r.aborted) {
      r.aborted = true;
      r.abort_at = now;
    }
    if (r.state == Row::State::kActive && now >= r.end) EndFault(r, now, p);
    if (r.state == Row::State::kWatching) {
      if (r.held && r.resumed_at < 0 && !Holding(p.phase) && p.phase != planner::Phase::kAbort) r.resumed_at = now;
      Judge(r, now, p, false);
    }
  }
}

void FaultCampaign::Finish(double now, const MissionProbe& p) {
  for (Row& r : rows_) {
    if (r.state == Row::State::kDone) continue;
    if (r.state == Row::State::kPending) {
      r.observed = "never injected: the mission ended first";  // not judged, not failed (a shortened soak)
      continue;
    }
    if (r.state == Row::State::kActive) EndFault(r, now, p);
    Judge(r, now, p, true);
  }
  if (!rows_.empty()) Save();
}

bool FaultCampaign::all_decided() const {
  for (const Row& r : rows_)
    if (r.state != Row::State::kDone) return false;
  return true;
}

int FaultCampaign::failed() const {
  int n = 0;
  for (const Row& r : rows_) n += r.state == Row::State::kDone && !r.pass;
  return n;
}

bool FaultCampaign::expected_abort_seen() const {
  for (const Row& r : rows_)
    if (r.fault.kind == Kind::kStateLoss && r.fault.duration_s >= abort_timeout_s_ && r.state == Row::State::kDone && r.aborted) return true;
  return false;
}

void FaultCampaign::WriteJson(Json& j) const {
  int injected = 0, decided = 0;
  for (const Row& r : rows_) {
    injected += r.state != Row::State::kPending;
    decided += r.state == Row::State::kDone;
  }
  j.Key("faults").BeginObject().Key("injected").Value(injected).Key("decided").Value(decided).Key("failed").Value(failed());
  j.Key("rows").BeginArray();
  for (const Row& r : rows_) {
    j.BeginObject().Key("fault").Value(std::string(FaultKindName(r.fault.kind))).Key("at_s").Value(r.fault.at_s);
    if (HasDuration(r.fault.kind)) j.Key("duration_s").Value(r.fault.duration_s);
    if (HasCount(r.fault.kind)) j.Key("count").Value(r.fault.count);
    if (r.fault.kind == Kind::kGpsJump) j.Key("offset_m").Value(r.fault.offset_m);
    j.Key("expected").Value(r.expected).Key("observed").Value(r.observed);
    j.Key("recover_s").Value(r.recover_s >= 0 ? r.recover_s : std::numeric_limits<double>::quiet_NaN());
    // What the planner did, beside the verdict (make soak judges its dropouts by these: at 20x on
    // loaded cores each wall millisecond of scheduling is 20 simulated ones).
    j.Key("held").Value(r.held).Key("aborted").Value(r.aborted).Key("resumed").Value(r.resumed_at >= 0);
    j.Key("decided").Value(r.state == Row::State::kDone).Key("pass").Value(r.state == Row::State::kDone && r.pass);
    j.EndObject();
  }
  j.EndArray().EndObject();
}

void FaultCampaign::Save() const {
  if (out_dir_.empty()) return;
  Json j;
  j.BeginObject();
  WriteJson(j);
  j.EndObject();
  std::ostringstream md;
  md << "| fault | at (s) | expected | observed | recovery (s) | verdict |\n|---|---|---|---|---|---|\n";
  for (const Row& r : rows_) {
    md << "| " << FaultKindName(r.fault.kind) << " | " << Fmt(r.fault.at_s) << " | " << r.expected << " | "
       << (r.state == Row::State::kDone || !r.observed.empty() ? r.observed : std::string("(not yet)")) << " | "
       << (r.recover_s >= 0 ? Fmt(r.recover_s, 2) : std::string("-")) << " | "
       << (r.state != Row::State::kDone ? "pending" : r.pass ? "pass" : "FAIL") << " |\n";
  }
  for (const auto& [name, text] : {std::pair<std::string, std::string>{"faults.json", j.str() + "\n"}, {"faults.md", md.str()}}) {
    const Status s = WriteFileAtomically(out_dir_ + "/" + name, text);
    if (!s.ok()) LOG(WARNING) << "fault: " << s.message();
  }
}

}  // namespace touchdown
