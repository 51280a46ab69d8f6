// OMPL 1.5 RRTConnect on `pgvl problems` files, for comparison with `pgvl plan`.
//
//   rrt_connect_ompl --problems FILE.json --out OUT.jsonl [--seed N] [--time-limit S] [--shortcut]
//                    [--nn gnat|linear] [--motion-check bisect|linear]
//   rrt_connect_ompl --problems FILE.json --check RESULTS.jsonl
//
// Solve mode writes one JSON line per problem, as `pgvl plan` does:
//   {"id", "solved", "time_ms", "path", "path_length", "plan_ms", "checks", "valid"}
// time_ms is the wall time of `planner->solve(...)` (plus, with --shortcut, OMPL's
// PathSimplifier::shortcutPath + reduceVertices) on one thread, after all setup. `checks` counts
// state-validity calls inside that window; `valid` re-checks the path with the same linear
// motion check as pgvl's `path_valid` (endpoints included).
//
// Defaults are OMPL's own: GNAT nearest neighbours, DiscreteMotionValidator (end state, then the
// intermediate states in bisection order). `--nn linear --motion-check linear` swaps in
// NearestNeighborsLinear and a validator that checks the end state, then the intermediate states
// in order from the first argument, as pgvl does: a variant closer to pgvl's implementation.
//
// Check mode re-checks the paths of any results file (pgvl's or ours) with this file's geometry
// and prints a summary: a cross-check that both sides use the same collision model.
//
// Geometry: identical to crates/pgvl-world/src/arm.rs (`links`, `collides`,
// `segment_point_distance_sq`): link i runs from joint i along q0+..+qi, a configuration is
// valid iff every joint is within [lo, hi] and no link segment is within (r + link_radius) of an
// obstacle centre (`<=` collides). No self-collision.
//
// Build (Debian bookworm: apt-get install libompl-dev nlohmann-json3-dev), as run.sh does:
//   g++ -O2 -std=c++17 -I/usr/include/ompl-1.5 -I/usr/include/eigen3 rrt_connect_ompl.cpp -o rrt_connect_ompl -lompl

#include <ompl/base/MotionValidator.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/ScopedState.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/config.h>
#include <ompl/datastructures/NearestNeighborsLinear.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <nlohmann/json.hpp>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;
using json = nlohmann::json;

struct Circle
{
    double cx, cy, r;
};

struct Arm
{
    std::vector<double> lengths;
    double link_radius = 0.0;
    double base[2] = {0.0, 0.0};
    std::vector<std::array<double, 2>> limits;

    size_t dof() const
    {
        return lengths.size();
    }

    bool within_limits(const double *q) const
    {
        for (size_t i = 0; i < dof(); ++i)
            if (!(q[i] >= limits[i][0] && q[i] <= limits[i][1]))
                return false;
        return true;
    }

    // Same arithmetic as arm.rs: links computed lazily, base first, circles inside.
    bool collides(const double *q, const std::vector<Circle> &circles) const
    {
        if (circles.empty())
            return false;
        double ax = base[0], ay = base[1], angle = 0.0;
        for (size_t i = 0; i < dof(); ++i)
        {
            angle += q[i];
            const double bx = ax + lengths[i] * std::cos(angle);
            const double by = ay + lengths[i] * std::sin(angle);
            for (const Circle &c : circles)
            {
                const double reach = c.r + link_radius;
                if (segment_point_distance_sq(ax, ay, bx, by, c.cx, c.cy) <= reach * reach)
                    return true;
            }
            ax = bx;
            ay = by;
        }
        return false;
    }

    static double segment_point_distance_sq(double ax, double ay, double bx, double by, double px0, double py0)
    {
        const double dx = bx - ax, dy = by - ay;
        const double px = px0 - ax, py = py0 - ay;
        const double len_sq = dx * dx + dy * dy;
        double t = 0.0;
        if (len_sq > 0.0)
            t = std::min(1.0, std::max(0.0, (px * dx + py * dy) / len_sq));
        const double ex = px - t * dx, ey = py - t * dy;
        return ex * ex + ey * ey;
    }

    bool is_valid(const double *q, const std::vector<Circle> &circles) const
    {
        return within_limits(q) && !collides(q, circles);
    }
};

struct Problem
{
    json id;
    std::vector<Circle> obstacles;
    std::vector<double> start, goal;
};

struct ProblemSet
{
    Arm arm;
    double resolution = 0.02;
    std::vector<Problem> problems;
};

static ProblemSet load(const std::string &file)
{
    std::ifstream in(file);
    if (!in)
        throw std::runtime_error("cannot open " + file);
    json j = json::parse(in);
    ProblemSet set;
    const json &r = j.at("robot");
    set.arm.lengths = r.at("link_lengths").get<std::vector<double>>();
    set.arm.link_radius = r.at("link_radius").get<double>();
    set.arm.base[0] = r.at("base").at(0).get<double>();
    set.arm.base[1] = r.at("base").at(1).get<double>();
    for (const json &l : r.at("joint_limits"))
        set.arm.limits.push_back({l.at(0).get<double>(), l.at(1).get<double>()});
    if (set.arm.limits.size() != set.arm.lengths.size())
        throw std::runtime_error("joint_limits and link_lengths differ in length");
    if (j.contains("motion_resolution"))
        set.resolution = j.at("motion_resolution").get<double>();
    for (const json &p : j.at("problems"))
    {
        Problem pr;
        pr.id = p.at("id");
        for (const json &o : p.at("obstacles"))
            pr.obstacles.push_back({o.at(0).get<double>(), o.at(1).get<double>(), o.at(2).get<double>()});
        pr.start = p.at("start").get<std::vector<double>>();
        pr.goal = p.at("goal").get<std::vector<double>>();
        set.problems.push_back(std::move(pr));
    }
    return set;
}

static double dist(const std::vector<double> &a, const std::vector<double> &b)
{
    double s = 0.0;
    for (size_t i = 0; i < a.size(); ++i)
        s += (a[i] - b[i]) * (a[i] - b[i]);
    return std::sqrt(s);
}

static double path_length(const std::vector<std::vector<double>> &path)
{
    double s = 0.0;
    for (size_t i = 1; i < path.size(); ++i)
        s += dist(path[i - 1], path[i]);
    return s;
}

// pgvl's `motion_valid`: b, then the n - 1 states between, n = ceil(d / res); a assumed valid.
static bool motion_valid(const Arm &arm, const std::vector<Circle> &c, const std::vector<double> &a,
                         const std::vector<double> &b, double res)
{
    if (!arm.is_valid(b.data(), c))
        return false;
    const size_t n = (size_t)std::ceil(dist(a, b) / res);
    std::vector<double> q(a.size());
    for (size_t i = 1; i < n; ++i)
    {
        const double t = (double)i / (double)n;
        for (size_t k = 0; k < a.size(); ++k)
            q[k] = a[k] + (b[k] - a[k]) * t;
        if (!arm.is_valid(q.data(), c))
            return false;
    }
    return true;
}

static bool path_valid(const Arm &arm, const std::vector<Circle> &c, const std::vector<std::vector<double>> &path,
                       double res)
{
    if (path.empty() || !arm.is_valid(path[0].data(), c))
        return false;
    for (size_t i = 1; i < path.size(); ++i)
        if (!motion_valid(arm, c, path[i - 1], path[i], res))
            return false;
    return true;
}

// OMPL's DiscreteMotionValidator with the intermediate states checked in order (pgvl's
// `motion_valid`) instead of by bisection: same states, same verdict, different cost.
class LinearMotionValidator : public ob::MotionValidator
{
public:
    using ob::MotionValidator::MotionValidator;

    bool checkMotion(const ob::State *s1, const ob::State *s2) const override
    {
        bool ok = si_->isValid(s2);
        if (ok)
        {
            const ob::StateSpacePtr &space = si_->getStateSpace();
            const unsigned int nd = space->validSegmentCount(s1, s2);
            ob::State *test = si_->allocState();
            for (unsigned int j = 1; j < nd && ok; ++j)
            {
                space->interpolate(s1, s2, (double)j / (double)nd, test);
                ok = si_->isValid(test);
            }
            si_->freeState(test);
        }
        (ok ? valid_ : invalid_)++;
        return ok;
    }

    bool checkMotion(const ob::State *s1, const ob::State *s2, std::pair<ob::State *, double> &last) const override
    {
        const ob::StateSpacePtr &space = si_->getStateSpace();
        const unsigned int nd = space->validSegmentCount(s1, s2);
        ob::State *test = si_->allocState();
        bool ok = true;
        for (unsigned int j = 1; j < nd && ok; ++j)
        {
            space->interpolate(s1, s2, (double)j / (double)nd, test);
            if (!si_->isValid(test))
            {
                ok = false;
                last.second = (double)(j - 1) / (double)nd;
            }
        }
        if (ok && !si_->isValid(s2))
        {
            ok = false;
            last.second = nd == 0 ? 0.0 : (double)(nd - 1) / (double)nd;
        }
        if (!ok && last.first)
            space->interpolate(s1, s2, last.second, last.first);
        si_->freeState(test);
        (ok ? valid_ : invalid_)++;
        return ok;
    }
};

static std::string num(double v)
{
    std::ostringstream s;
    s << std::setprecision(17) << v;
    return s.str();
}

static void usage()
{
    std::cerr << "usage: rrt_connect_ompl --problems FILE.json (--out OUT.jsonl [--seed N] [--time-limit S] "
                 "[--shortcut] [--nn gnat|linear] [--motion-check bisect|linear] | --check RESULTS.jsonl)\n";
    std::exit(2);
}

static int check_mode(const ProblemSet &set, const std::string &results)
{
    std::ifstream in(results);
    if (!in)
        throw std::runtime_error("cannot open " + results);
    std::string line;
    size_t n = 0, solved = 0, valid = 0, ends_ok = 0, straight_collides = 0;
    while (std::getline(in, line))
    {
        if (line.empty())
            continue;
        json r = json::parse(line);
        const Problem *p = nullptr;
        for (const Problem &cand : set.problems)
            if (cand.id == r.at("id"))
                p = &cand;
        if (!p)
            throw std::runtime_error("result for unknown id " + r.at("id").dump());
        ++n;
        if (!motion_valid(set.arm, p->obstacles, p->start, p->goal, set.resolution))
            ++straight_collides;
        if (!r.value("solved", false))
            continue;
        ++solved;
        auto path = r.at("path").get<std::vector<std::vector<double>>>();
        if (path_valid(set.arm, p->obstacles, path, set.resolution))
            ++valid;
        if (!path.empty() && dist(path.front(), p->start) < 1e-9 && dist(path.back(), p->goal) < 1e-9)
            ++ends_ok;
    }
    std::cout << results << ": " << n << " results, " << solved << " solved, " << valid
              << " paths valid under this checker, " << ends_ok << " start/goal endpoints exact, "
              << straight_collides << " straight start-goal motions in collision\n";
    return (valid == solved && ends_ok == solved) ? 0 : 1;
}

int main(int argc, char **argv)
{
    std::string problems_file, out_file, check_file;
    unsigned long seed = 1;
    double time_limit = 5.0;
    bool shortcut = false;
    std::string nn = "gnat", motion_check = "bisect";
    for (int i = 1; i < argc; ++i)
    {
        std::string a = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc)
                usage();
            return argv[++i];
        };
        if (a == "--problems")
            problems_file = next();
        else if (a == "--out")
            out_file = next();
        else if (a == "--check")
            check_file = next();
        else if (a == "--seed")
            seed = std::stoul(next());
        else if (a == "--time-limit")
            time_limit = std::stod(next());
        else if (a == "--shortcut")
            shortcut = true;
        else if (a == "--nn")
            nn = next();
        else if (a == "--motion-check")
            motion_check = next();
        else
            usage();
    }
    if (problems_file.empty() || (out_file.empty() == check_file.empty()) ||
        (nn != "gnat" && nn != "linear") || (motion_check != "bisect" && motion_check != "linear"))
        usage();

    try
    {
        ProblemSet set = load(problems_file);
        if (!check_file.empty())
            return check_mode(set, check_file);

        // Quiet: OMPL_INFORM in solve() would otherwise print inside the timed window.
        ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
        // OMPL ignores seed 0; every RNG (sampler, simplifier) draws its seed from this one.
        ompl::RNG::setSeed(seed == 0 ? 1 : (std::uint_fast32_t)seed);

        std::ofstream out(out_file);
        if (!out)
            throw std::runtime_error("cannot write " + out_file);
        const Arm &arm = set.arm;
        const size_t dof = arm.dof();
        bool reported = false;

        for (const Problem &p : set.problems)
        {
            auto space = std::make_shared<ob::RealVectorStateSpace>(dof);
            ob::RealVectorBounds bounds(dof);
            for (size_t i = 0; i < dof; ++i)
            {
                bounds.setLow(i, arm.limits[i][0]);
                bounds.setHigh(i, arm.limits[i][1]);
            }
            space->setBounds(bounds);
            auto si = std::make_shared<ob::SpaceInformation>(space);
            unsigned long checks = 0;
            const std::vector<Circle> &circles = p.obstacles;
            si->setStateValidityChecker([&](const ob::State *s) {
                ++checks;
                return arm.is_valid(s->as<ob::RealVectorStateSpace::StateType>()->values, circles);
            });
            // OMPL's resolution is a fraction of the space's maximum extent: longest valid
            // segment = fraction * extent, validSegmentCount = ceil(d / longest valid segment).
            si->setStateValidityCheckingResolution(set.resolution / space->getMaximumExtent());
            if (motion_check == "linear")
                si->setMotionValidator(std::make_shared<LinearMotionValidator>(si));
            si->setup();

            ob::ScopedState<> start(space), goal(space);
            for (size_t i = 0; i < dof; ++i)
            {
                start[i] = p.start[i];
                goal[i] = p.goal[i];
            }
            auto pdef = std::make_shared<ob::ProblemDefinition>(si);
            pdef->setStartAndGoalStates(start, goal);
            auto planner = std::make_shared<og::RRTConnect>(si);
            if (nn == "linear")
                planner->setNearestNeighbors<ompl::NearestNeighborsLinear>();
            planner->setProblemDefinition(pdef);
            if (!planner->isSetup()) // setNearestNeighbors() already ran setup()
                planner->setup();
            og::PathSimplifier simplifier(si);

            if (!reported)
            {
                reported = true;
                std::cerr << "OMPL " << OMPL_MAJOR_VERSION << "." << OMPL_MINOR_VERSION << "." << OMPL_PATCH_VERSION
                          << ": max extent " << num(space->getMaximumExtent())
                          << ", longest valid segment " << num(space->getLongestValidSegmentLength())
                          << " (motion_resolution " << num(set.resolution) << "), range "
                          << num(planner->getRange()) << ", intermediate states "
                          << planner->getIntermediateStates() << ", nn " << nn << ", motion check "
                          << motion_check << "\n";
            }

            const bool start_ok = arm.is_valid(p.start.data(), circles) && p.start.size() == dof;
            const bool goal_ok = arm.is_valid(p.goal.data(), circles) && p.goal.size() == dof;
            checks = 0;

            auto t0 = std::chrono::steady_clock::now();
            ob::PlannerStatus status = planner->solve(ob::timedPlannerTerminationCondition(time_limit));
            auto t1 = std::chrono::steady_clock::now();
            const bool solved = status == ob::PlannerStatus::EXACT_SOLUTION;
            std::vector<std::vector<double>> path, raw_path;
            bool ompl_check = false;
            double raw_length = NAN;
            if (solved)
            {
                auto *pg = pdef->getSolutionPath()->as<og::PathGeometric>();
                raw_length = pg->length();
                if (shortcut)
                    for (ob::State *s : pg->getStates())
                    {
                        const double *v = s->as<ob::RealVectorStateSpace::StateType>()->values;
                        raw_path.emplace_back(v, v + dof);
                    }
                auto t2 = std::chrono::steady_clock::now();
                if (shortcut)
                {
                    // Random shortcuts until 100 tries in a row gain nothing (pgvl's
                    // SHORTCUT_PATIENCE), then OMPL's (randomised) vertex reduction.
                    simplifier.shortcutPath(*pg, 1000000, 100);
                    simplifier.reduceVertices(*pg);
                }
                auto t3 = std::chrono::steady_clock::now();
                t1 += t3 - t2;
                ompl_check = pg->check(); // every motion through OMPL's own motion validator
                for (ob::State *s : pg->getStates())
                {
                    const double *v = s->as<ob::RealVectorStateSpace::StateType>()->values;
                    path.emplace_back(v, v + dof);
                }
            }
            const double time_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
            json line;
            line["id"] = p.id;
            line["solved"] = solved;
            line["time_ms"] = time_ms;
            line["path"] = path;
            line["path_length"] = solved ? json(path_length(path)) : json(nullptr);
            line["raw_path_length"] = solved ? json(raw_length) : json(nullptr);
            if (shortcut)
                line["raw_path"] = raw_path;
            line["checks"] = checks;
            line["ompl_check"] = ompl_check;
            line["status"] = status.asString();
            line["valid"] = solved && path_valid(arm, circles, path, set.resolution) &&
                            dist(path.front(), p.start) < 1e-9 && dist(path.back(), p.goal) < 1e-9;
            if (!start_ok || !goal_ok)
                line["error"] = !start_ok ? "invalid start" : "invalid goal";
            out << line.dump(-1, ' ', false, json::error_handler_t::replace) << "\n";
        }
    }
    catch (const std::exception &e)
    {
        std::cerr << "rrt_connect_ompl: " << e.what() << "\n";
        return 1;
    }
    return 0;
}
