// OMPL 1.5 RRTConnect on MotionBenchMaker's Panda problems with pgvl's collision model (through
// the C ABI of bench/ompl-panda/capi.rs), for comparison with pgvl's own RRT-Connect (the
// `mbm_plan` example of pgvl-panda) on the same checker.
//
//   rrt_connect_panda MBM.json OUT.json [discrete|pgvl] [SEED]
//
// MBM.json is scripts/mbm_to_json.py's file. The state space is VAMP's joint limits, the fingers
// 0.065 m open, RRTConnect's range 1.0, motions checked 1/32 rad apart, one thread, 5 s per
// problem. `discrete` (default): OMPL's DiscreteMotionValidator, its resolution set to 1/32 rad
// (a fraction of the space's maximum extent), each state checked by pgvl_panda_is_valid;
// `pgvl`: a motion validator that hands the whole motion to pgvl_panda_motion_valid (pgvl's
// batched check, eight states at a time). `plan_ns` is the wall time of `solve()`, after all
// setup. Prints per set: solved, median and 95th percentile of plan_ns (µs).
//
// Build (Debian bookworm: apt-get install libompl-dev nlohmann-json3-dev), as run.sh does:
//   g++ -O2 -std=c++17 -I/usr/include/ompl-1.5 -I/usr/include/eigen3 rrt_connect_panda.cpp \
//       -o rrt_connect_panda -lompl -L target/release -lpgvl_panda_capi

#include <ompl/base/MotionValidator.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/ScopedState.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

extern "C" {
void *pgvl_panda_checker(const char *obstacles_json, double opening, int vamp_limits);
int pgvl_panda_is_valid(const void *checker, const double *q);
int pgvl_panda_motion_valid(const void *checker, const double *a, const double *b, double resolution);
void pgvl_panda_free(void *checker);
}

namespace ob = ompl::base;
namespace og = ompl::geometric;
using json = nlohmann::json;

static const double LIMITS[7][2] = {{-2.9671, 2.9671}, {-1.8326, 1.8326}, {-2.9671, 2.9671}, {-3.1416, 0.0873},
                                    {-2.9671, 2.9671}, {-0.0873, 3.8223}, {-2.9671, 2.9671}};
static const double RESOLUTION = 1.0 / 32.0;

static void copy7(const ob::State *s, double *out) {
    const auto *v = s->as<ob::RealVectorStateSpace::StateType>()->values;
    for (int i = 0; i < 7; ++i) out[i] = v[i];
}

// A motion validator that hands the whole motion to pgvl's batched check.
class PgvlMotions : public ob::MotionValidator {
  public:
    PgvlMotions(const ob::SpaceInformationPtr &si, const void *checker) : ob::MotionValidator(si), checker_(checker) {}
    bool checkMotion(const ob::State *a, const ob::State *b) const override {
        double qa[7], qb[7];
        copy7(a, qa);
        copy7(b, qb);
        bool ok = pgvl_panda_motion_valid(checker_, qa, qb, RESOLUTION) != 0;
        ok ? valid_++ : invalid_++;
        return ok;
    }
    bool checkMotion(const ob::State *a, const ob::State *b, std::pair<ob::State *, double> &last) const override {
        bool ok = checkMotion(a, b);
        if (!ok) {
            // RRTConnect does not use the last valid state; report the start.
            if (last.first != nullptr) si_->copyState(last.first, a);
            last.second = 0.0;
        }
        return ok;
    }

  private:
    const void *checker_;
};

static double quantile(std::vector<double> v, double p) {
    if (v.empty()) return NAN;
    std::sort(v.begin(), v.end());
    size_t rank = std::max<size_t>(1, std::min(v.size(), (size_t)std::ceil(p * v.size())));
    return v[rank - 1];
}

int main(int argc, char **argv) {
    if (argc < 3) {
        std::cerr << "usage: rrt_connect_panda MBM.json OUT.json [discrete|pgvl] [SEED]\n";
        return 2;
    }
    std::string mode = argc > 3 ? argv[3] : "discrete";
    if (mode != "discrete" && mode != "pgvl") {
        std::cerr << "mode `" << mode << "`: expected discrete or pgvl\n";
        return 2;
    }
    ompl::RNG::setSeed(argc > 4 ? std::stoul(argv[4]) : 1);
    ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
    json input;
    {
        std::ifstream f(argv[1]);
        if (!f) {
            std::cerr << argv[1] << ": cannot read\n";
            return 2;
        }
        f >> input;
    }
    json out = {{"planner", "OMPL RRTConnect"}, {"motion_check", mode}, {"range", 1.0}, {"resolution", RESOLUTION}};
    printf("| set | solved | plan median (µs) | plan p95 (µs) |\n|---|---|---|---|\n");
    for (auto &[name, problems] : input["sets"].items()) {
        json rows = json::array();
        std::vector<double> times;
        int solved = 0;
        for (auto &p : problems) {
            void *checker = pgvl_panda_checker(p["obstacles"].dump().c_str(), 0.065, 1);
            if (checker == nullptr) return 2;
            auto space = std::make_shared<ob::RealVectorStateSpace>(7);
            ob::RealVectorBounds bounds(7);
            for (int i = 0; i < 7; ++i) {
                bounds.setLow(i, LIMITS[i][0]);
                bounds.setHigh(i, LIMITS[i][1]);
            }
            space->setBounds(bounds);
            auto si = std::make_shared<ob::SpaceInformation>(space);
            si->setStateValidityChecker([checker](const ob::State *s) {
                double q[7];
                copy7(s, q);
                return pgvl_panda_is_valid(checker, q) != 0;
            });
            if (mode == "pgvl") si->setMotionValidator(std::make_shared<PgvlMotions>(si, checker));
            else si->setStateValidityCheckingResolution(RESOLUTION / space->getMaximumExtent());
            si->setup();
            ob::ScopedState<> start(space), goal(space);
            for (int i = 0; i < 7; ++i) {
                start[i] = p["start"][i].get<double>();
                goal[i] = p["goal"][i].get<double>();
            }
            auto pdef = std::make_shared<ob::ProblemDefinition>(si);
            pdef->setStartAndGoalStates(start, goal);
            auto planner = std::make_shared<og::RRTConnect>(si);
            planner->setRange(1.0);
            planner->setProblemDefinition(pdef);
            planner->setup();
            auto t0 = std::chrono::steady_clock::now();
            ob::PlannerStatus status = planner->solve(ob::timedPlannerTerminationCondition(5.0));
            double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
            bool ok = status == ob::PlannerStatus::EXACT_SOLUTION;
            json row = {{"id", p["id"]}, {"solved", ok}, {"plan_ns", (long long)ns}, {"simplify_ns", 0}};
            if (ok) {
                auto *path = pdef->getSolutionPath()->as<og::PathGeometric>();
                row["length"] = path->length();
                times.push_back(ns / 1e3);
                ++solved;
            }
            rows.push_back(row);
            pgvl_panda_free(checker);
        }
        printf("| %s | %d/%zu | %.1f | %.1f |\n", name.c_str(), solved, problems.size(), quantile(times, 0.5),
               quantile(times, 0.95));
        out["sets"][name] = rows;
    }
    std::ofstream(argv[2]) << out.dump();
    return 0;
}
