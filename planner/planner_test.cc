#include "planner/planner.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace touchdown::planner {
namespace {

class FakeCandidates : public CandidateSource {
 public:
  std::vector<Candidate> Candidates() const override { return list; }
  std::vector<Candidate> list;
};

// Kinematic vehicle: flies toward the current waypoint at the commanded
// horizontal and vertical speeds, and stops on the ground.
struct Vehicle {
  Eigen::Vector3d p;
  double ground = -1e9;
  void Fly(const WaypointCommand& c, double dt) {
    Eigen::Vector3d d = c.current - p;
    const Eigen::Vector2d h = d.head<2>();
    const double hs = std::max<double>(c.v_cruise1, 0.0) * dt, vs = std::max<double>(c.v_vert, 0.2) * dt;
    if (h.norm() > hs) p.head<2>() += h.normalized() * hs;
    else p.head<2>() = c.current.head<2>();
    p.z() = std::max(ground, p.z() + std::clamp(d.z(), -vs, vs));
  }
};

PlannerOptions Options() {
  PlannerOptions o;
  o.leg_spacing_m = 50;
  return o;
}

TEST(Planner, BoxSearchExpandsOutwardWithSquareLegsAtConstantAltitude) {
  Planner pl(Options());
  ASSERT_TRUE(pl.Enable({0, {100, 200, 150}}, 30).ok());
  const auto& v = pl.box_vertices();
  ASSERT_GT(v.size(), 10u);
  Eigen::Vector2d prev(100, 200);
  double last_r = 0;
  for (size_t k = 0; k < v.size(); ++k) {
    const Eigen::Vector2d leg = v[k] - prev;
    EXPECT_NEAR(leg.norm(), 50.0 * (k / 2 + 1), 1e-9) << k;
    EXPECT_TRUE(std::abs(leg.x()) < 1e-9 || std::abs(leg.y()) < 1e-9);  // axis-aligned
    if (k % 4 == 3) {
      const double r = (v[k] - Eigen::Vector2d(100, 200)).norm();
      EXPECT_GT(r, last_r);  // each loop ends farther out
      last_r = r;
    }
    prev = v[k];
  }
  FakeCandidates none;
  const auto c = pl.Step(0, VehicleFix{0, {100, 200, 150}}, none);
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(c->mode, FlightMode::kBoxSearch);
  EXPECT_DOUBLE_EQ(c->current.z(), 150);
  EXPECT_DOUBLE_EQ(c->next.z(), 150);
  EXPECT_FLOAT_EQ(c->v_cruise1, 8.0f);
}

// Box search, candidate, spiral, hold, approval, descent, landing.
TEST(Planner, FullMissionLandsOnTheCandidate) {
  Planner pl(Options());
  Vehicle veh{{0, 0, 130}, 12.0};
  ASSERT_TRUE(pl.Enable({0, veh.p}, 10).ok());
  FakeCandidates cands;
  const double dt = 0.1;
  std::vector<Phase> seen;
  for (int k = 0; k < 20000 && pl.phase() != Phase::kLanded; ++k) {
    const double t = k * dt;
    if (t > 30 && cands.list.empty()) cands.list.push_back({7, {60, -40}, 12.0, 1.0});
    const auto c = pl.Step(t, VehicleFix{t, veh.p}, cands);
    ASSERT_TRUE(c.has_value());
    ASSERT_TRUE(pl.InEnvelope(*c));
    if (seen.empty() || seen.back() != pl.phase()) seen.push_back(pl.phase());
    if (pl.phase() == Phase::kHoldForApproval && t > 0) pl.OnOperator(OperatorCommand::kApproveLanding, static_cast<uint32_t>(k));
    veh.Fly(*c, dt);
  }
  ASSERT_EQ(pl.phase(), Phase::kLanded);
  EXPECT_LT((veh.p.head<2>() - Eigen::Vector2d(60, -40)).norm(), 1.0);
  EXPECT_NEAR(veh.p.z(), 12.0, 1e-9);  // on the ground
  const std::vector<Phase> expected = {Phase::kBoxSearch, Phase::kSpiral, Phase::kHoldForApproval, Phase::kDescent,
                                       Phase::kFinalDescent, Phase::kLanded};
  EXPECT_EQ(seen, expected);
}

// A candidate the map has not resolved is approached and held over, never
// descended onto: approval waits for it to resolve (the spiral's closer
// look), and a site that does not within resolve_timeout_s is rejected for
// the next one. With require_resolved off (simulation only), approval alone
// starts the descent.
TEST(Planner, AnUnresolvedSiteIsHeldOverUntilResolvedOrRejected) {
  for (const auto& [resolves, require] : {std::pair{true, true}, {false, true}, {false, false}}) {
    SCOPED_TRACE(std::to_string(resolves) + " " + std::to_string(require));
    PlannerOptions o = Options();
    o.resolve_timeout_s = 20;
    o.require_resolved = require;
    Planner pl(o);
    Vehicle veh{{0, 0, 130}, 12.0};
    ASSERT_TRUE(pl.Enable({0, veh.p}, 10).ok());
    FakeCandidates cands;
    Candidate a{7, {60, -40}, 12.0, 1.0};
    a.resolved = false;
    cands.list = {a, {8, {-50, 30}, 12.0, 1.2}};
    const double dt = 0.1;
    double hold_start = -1, descent_at = -1;
    for (int k = 0; k < 30000 && pl.phase() != Phase::kLanded; ++k) {
      const double t = k * dt;
      const auto c = pl.Step(t, VehicleFix{t, veh.p}, cands);
      ASSERT_TRUE(c.has_value());
      ASSERT_TRUE(pl.InEnvelope(*c));
      if (pl.phase() == Phase::kHoldForApproval) {
        if (hold_start < 0) hold_start = t;
        pl.OnOperator(OperatorCommand::kApproveLanding, static_cast<uint32_t>(k));  // approved at once: it must not matter
        if (pl.site()->id == 7 && require) {
          EXPECT_FALSE(pl.site_resolved());
          // The closer look resolves it 5 s into the hover.
          if (resolves && t > hold_start + 5) cands.list[0].resolved = true;
        }
      }
      if (pl.phase() == Phase::kDescent && descent_at < 0) {
        descent_at = t;
        EXPECT_EQ(pl.site_resolved(), require || resolves);
      }
      veh.Fly(*c, dt);
    }
    ASSERT_EQ(pl.phase(), Phase::kLanded);
    const Eigen::Vector2d landed_on = resolves || !require ? Eigen::Vector2d(60, -40) : Eigen::Vector2d(-50, 30);
    // (The descent starts wherever the hover was reached, within waypoint_reached_m.)
    EXPECT_LT((veh.p.head<2>() - landed_on).norm(), o.waypoint_reached_m);
    if (resolves) {
      EXPECT_GT(descent_at, hold_start + 5);
      EXPECT_LT(descent_at, hold_start + 6);
    }
  }
}

// The map's ground under the site is an estimate. Whether it reads the
// ground high or low, the final descent goes on to contact and the planner
// calls it landed only there; a vehicle that stops in the air is not landed.
TEST(Planner, TheFinalDescentGoesOnToContactWhereverTheMapPutTheGround) {
  struct Case {
    double map_ground, true_ground;
    bool lands;
  };
  for (const Case& k : {Case{12.4, 12.0, true}, Case{12.0, 12.6, true}, Case{12.0, 12.0, true},
                        Case{12.0, 15.0, false}}) {  // the last: stopped 3 m above the map's ground
    Planner pl(Options());
    Vehicle veh{{60, -40, 40}, k.true_ground};
    ASSERT_TRUE(pl.Enable({0, veh.p}, 10).ok());
    FakeCandidates cands;
    cands.list.push_back({7, {60, -40}, k.map_ground, 1.0});
    const double dt = 0.1;
    double contact_t = -1, landed_t = -1;
    for (int k2 = 0; k2 < 6000 && pl.phase() != Phase::kLanded; ++k2) {
      const double t = k2 * dt;
      const auto c = pl.Step(t, VehicleFix{t, veh.p}, cands);
      ASSERT_TRUE(c.has_value());
      ASSERT_TRUE(pl.InEnvelope(*c));
      if (pl.phase() == Phase::kHoldForApproval) pl.OnOperator(OperatorCommand::kApproveLanding, static_cast<uint32_t>(k2));
      if (pl.phase() == Phase::kFinalDescent || pl.phase() == Phase::kLanded) {
        EXPECT_EQ(c->mode, FlightMode::kLanding);
        EXPECT_NEAR(c->current.z(), k.map_ground - Options().landing_overshoot_m, 1e-9);  // aims below the map's ground
      }
      veh.Fly(*c, dt);
      if (contact_t < 0 && veh.p.z() <= k.true_ground) contact_t = t;
      if (landed_t < 0 && pl.phase() == Phase::kLanded) landed_t = t;
    }
    if (k.lands) {
      ASSERT_EQ(pl.phase(), Phase::kLanded) << k.map_ground << " " << k.true_ground;
      EXPECT_DOUBLE_EQ(veh.p.z(), k.true_ground);
      ASSERT_GE(contact_t, 0);
      EXPECT_GE(landed_t - contact_t, Options().contact_settle_s - 0.15);  // only once the descent has stalled
      EXPECT_LE(landed_t - contact_t, Options().contact_settle_s + 0.5);
    } else {
      EXPECT_EQ(pl.phase(), Phase::kFinalDescent) << "stopped in the air, above the contact band";
    }
  }
}

TEST(Planner, VisionOrOperatorRejectionMovesOnAndAbortHolds) {
  Planner pl(Options());
  Vehicle veh{{0, 0, 130}};
  ASSERT_TRUE(pl.Enable({0, veh.p}, 10).ok());
  FakeCandidates cands;
  cands.list = {{1, {80, 0}, 10, 1.0}, {2, {-80, 0}, 10, 2.0}};
  auto step = [&](double t) {
    const auto c = pl.Step(t, VehicleFix{t, veh.p}, cands);
    veh.Fly(*c, 0.1);
    return *c;
  };
  step(0);
  ASSERT_EQ(pl.phase(), Phase::kSpiral);
  EXPECT_EQ(pl.site()->id, 1u);
  cands.list[0].score = 5.0;  // the map now rates site 1 much worse
  step(0.1);
  ASSERT_EQ(pl.phase(), Phase::kSpiral);
  EXPECT_EQ(pl.site()->id, 2u);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kRejectSite, 1), Planner::OperatorOutcome::kTaken);
  const auto c = step(0.2);
  EXPECT_EQ(pl.phase(), Phase::kBoxSearch);  // no candidate left
  EXPECT_EQ(c.mode, FlightMode::kBoxSearch);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kAbort, 2), Planner::OperatorOutcome::kTaken);
  const auto a = step(0.3);
  EXPECT_EQ(pl.phase(), Phase::kAbort);
  EXPECT_EQ(a.mode, FlightMode::kAbort);
  EXPECT_LT((a.current - veh.p).norm(), 2.0);  // holds where it is
}

TEST(Planner, StateLossHoldsThenAbortsAndRecovers) {
  Planner pl(Options());
  ASSERT_TRUE(pl.Enable({0, {0, 0, 100}}, 0).ok());
  FakeCandidates none;
  ASSERT_EQ(pl.Step(0, VehicleFix{0, {0, 0, 100}}, none)->mode, FlightMode::kBoxSearch);
  const auto hold = pl.Step(1.0, VehicleFix{0, {0, 0, 100}}, none);  // fix is 1 s old
  EXPECT_EQ(pl.phase(), Phase::kStateLossHold);
  EXPECT_EQ(hold->mode, FlightMode::kHold);
  EXPECT_EQ(pl.Step(1.1, VehicleFix{1.1, {1, 0, 100}}, none)->mode, FlightMode::kBoxSearch);  // back
  pl.Step(5.0, VehicleFix{1.1, {1, 0, 100}}, none);
  EXPECT_EQ(pl.phase(), Phase::kStateLossHold);
  EXPECT_EQ(pl.Step(17.0, VehicleFix{1.1, {1, 0, 100}}, none)->mode, FlightMode::kAbort);
  EXPECT_EQ(pl.phase(), Phase::kAbort);
  // NaN fixes count as missing.
  Planner p2(Options());
  ASSERT_TRUE(p2.Enable({0, {0, 0, 100}}, 0).ok());
  p2.Step(0.2, VehicleFix{0.2, {NAN, 0, 100}}, none);
  EXPECT_EQ(p2.phase(), Phase::kStateLossHold);
}

TEST(Planner, DuplicateOrOutOfOrderOperatorSequencesAreIgnored) {
  Planner pl(Options());
  ASSERT_TRUE(pl.Enable({0, {0, 0, 100}}, 0).ok());
  using O = Planner::OperatorOutcome;
  using S = Planner::OperatorSource;
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 10), O::kTaken);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kAbort, 10), O::kDuplicate);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kAbort, 3), O::kDuplicate);
  EXPECT_EQ(pl.phase(), Phase::kBoxSearch);
  // Issue 25: the monitor has its own sequence space; its commands never make the link's next one a duplicate.
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kApproveLanding, 1, S::kMonitor), O::kNotNow);  // no site to approve
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kRejectSite, 2, S::kMonitor), O::kNotNow);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kRejectSite, 2, S::kMonitor), O::kDuplicate);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 11), O::kTaken);  // the link's next
  // Wrap-safe: the link's counter runs through 0xFFFFFFFF to 0 and on.
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 0xFFFFFFFEu), O::kDuplicate);  // 13 behind 11, modulo 2^32
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 0x7FFFFFF0u), O::kTaken);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 0xFFFFFFE0u), O::kTaken);  // (exactly 2^31 ahead is undefined in RFC 1982: not after)
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 0xFFFFFFFFu), O::kTaken);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 0), O::kTaken);
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kResumeSearch, 0xFFFFFFFFu), O::kDuplicate);  // behind 0 now
  EXPECT_EQ(pl.OnOperator(OperatorCommand::kAbort, 1), O::kTaken);
  EXPECT_EQ(pl.phase(), Phase::kAbort);
  EXPECT_TRUE(SequenceAfter(0, 0xFFFFFFFFu));
  EXPECT_FALSE(SequenceAfter(0xFFFFFFFFu, 0));
  EXPECT_FALSE(SequenceAfter(5, 5));
}

// Randomised candidate lists and operator commands: no command ever leaves the envelope.
TEST(Planner, EnvelopeNeverViolatedUnderRandomisedInputs) {
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int run = 0; run < 40; ++run) {
    PlannerOptions o = Options();
    o.geofence_radius_m = 400;
    Planner pl(o);
    Vehicle veh{{0, 0, 120}};
    ASSERT_TRUE(pl.Enable({0, veh.p}, 0).ok());
    FakeCandidates cands;
    uint32_t seq = 0;
    for (int k = 0; k < 3000; ++k) {
      const double t = 0.1 * k;
      if (k % 200 == 0) {
        cands.list.clear();
        for (int c = 0; c < 3; ++c)  // some far outside the geofence, some with absurd heights
          cands.list.push_back({static_cast<uint64_t>(k + c), {900 * u(rng), 900 * u(rng)}, 50 * u(rng), 1 + u(rng)});
      }
      if (k % 97 == 0) pl.OnOperator(static_cast<OperatorCommand>(1 + rng() % 4), ++seq);
      const bool drop = k % 500 > 490;  // short state gaps
      const auto c = pl.Step(t, drop ? std::optional<VehicleFix>(VehicleFix{t - 2, veh.p}) : VehicleFix{t, veh.p}, cands);
      ASSERT_TRUE(c.has_value());
      ASSERT_TRUE(pl.InEnvelope(*c)) << "run " << run << " step " << k << " phase " << PhaseName(pl.phase());
      veh.Fly(*c, 0.1);
    }
  }
}

TEST(PlannerOptions, ValidationAndEnableChecks) {
  EXPECT_TRUE(PlannerOptions().Validate().ok());
  PlannerOptions o;
  o.leg_spacing_m = 0;
  EXPECT_NE(o.Validate().message().find("planner.leg_spacing_m"), std::string::npos);
  o = {};
  o.state_abort_timeout_s = 0.1;
  EXPECT_NE(o.Validate().message().find("state_abort_timeout_s"), std::string::npos);
  o = {};
  o.cruise_speed_mps = 50;
  EXPECT_FALSE(o.Validate().ok());
  // Issue 25: 2^30 turns of 4 points overflowed int and crashed the planner.
  o = {};
  o.spiral_turns = 1073741824;
  o.spiral_points_per_turn = 4;
  EXPECT_NE(o.Validate().message().find("planner.spiral_turns"), std::string::npos);
  o.spiral_turns = 100;
  o.spiral_points_per_turn = 360;
  EXPECT_NE(o.Validate().message().find("at most 10000"), std::string::npos);
  o.spiral_points_per_turn = 100;
  EXPECT_TRUE(o.Validate().ok());
  Planner pl(PlannerOptions{});
  EXPECT_FALSE(pl.Enable({0, {0, 0, 5}}, 0).ok());     // 5 m AGL: below the envelope
  EXPECT_FALSE(pl.Enable({0, {NAN, 0, 100}}, 0).ok());
  FakeCandidates none;
  EXPECT_FALSE(pl.Step(0, VehicleFix{0, {0, 0, 100}}, none).has_value());  // disabled
}

TEST(Planner, AVehicleThatCarriedOnToTheNextVertexDoesNotDeadlockTheSearch) {
  Planner pl(Options());
  ASSERT_TRUE(pl.Enable({0, {0, 0, 100}}, 0).ok());
  FakeCandidates none;
  const auto& v = pl.box_vertices();
  // The flight computer missed vertex 0 by more than the reached radius and flew on to vertex 1.
  const auto c = pl.Step(0.1, VehicleFix{0.1, {v[1].x(), v[1].y(), 100}}, none);
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(pl.box_vertices_reached(), 2u);
  EXPECT_NEAR((c->current.head<2>() - v[2]).norm(), 0.0, 1e-9);
}

TEST(Planner, SpiralVerticalSpeedKeepsEachLegAStraightLine) {
  PlannerOptions o = Options();
  o.spiral_radius_m = 20;
  o.spiral_turns = 1;
  o.spiral_points_per_turn = 8;
  Planner pl(o);
  ASSERT_TRUE(pl.Enable({0, {0, 0, 100}}, 0).ok());
  FakeCandidates cands;
  cands.list = {Candidate{1, {30, 0}, 0, 0.1}};
  const auto c = pl.Step(0.1, VehicleFix{0.1, {0, 0, 100}}, cands);
  ASSERT_EQ(pl.phase(), Phase::kSpiral);
  const double run = (c->current - c->past).head<2>().norm(), rise = std::abs(c->current.z() - c->past.z());
  EXPECT_GE(c->v_vert + 1e-6, std::min(o.max_vertical_speed_mps, c->v_cruise1 * rise / run));
  EXPECT_TRUE(pl.InEnvelope(*c));
}

}  // namespace
}  // namespace touchdown::planner
