// plan_scene: load a planner exported by `sigp export` (TorchScript) with
// libtorch, plan one step of a scene read from a text file, print the result.
//
//   usage: plan_scene PLANNER.pt SCENE.txt
//
// Scene file (see scene.txt): whitespace-separated tokens, '#' to the end of
// a line is a comment.
//   robot_history M   then M rows "x y"
//   robot_goal x y
//   peds N M          then N * M rows "x y observed" (observed: 0 or 1)
//   peds_radius r_0 ... r_{N-1}   optional: each person's body radius (m)
//
// Output (one "key values..." line each, %.9g):
//   velocity vx vy
//   robot_basis l
//   ped_bases k_0 ... k_{n-1}
//   score s
#include <torch/script.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

class Tokens {
 public:
  explicit Tokens(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot open scene file " + path);
    std::string line;
    while (std::getline(in, line)) {
      const auto hash = line.find('#');
      if (hash != std::string::npos) line.erase(hash);
      std::istringstream ls(line);
      std::string tok;
      while (ls >> tok) toks_.push_back(tok);
    }
  }

  bool done() const { return pos_ >= toks_.size(); }

  std::string word() {
    if (pos_ >= toks_.size()) throw std::runtime_error("scene file ends early");
    return toks_[pos_++];
  }

  void expect(const std::string& key) {
    const std::string got = word();
    if (got != key) throw std::runtime_error("scene file: expected '" + key + "', got '" + got + "'");
  }

  double number() {
    const std::string tok = word();
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);  // accepts "nan", "inf"
    if (end == tok.c_str() || *end != '\0') throw std::runtime_error("scene file: not a number: '" + tok + "'");
    return v;
  }

  int64_t count() {
    const double v = number();
    if (!(v >= 0) || v != std::floor(v)) throw std::runtime_error("scene file: expected a count");
    return static_cast<int64_t>(v);
  }

 private:
  std::vector<std::string> toks_;
  size_t pos_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: " << argv[0] << " PLANNER.pt SCENE.txt\n";
    return 2;
  }
  try {
    Tokens in(argv[2]);
    in.expect("robot_history");
    const int64_t m_r = in.count();
    auto robot_history = torch::empty({m_r, 2}, torch::kFloat32);
    auto rh = robot_history.accessor<float, 2>();
    for (int64_t t = 0; t < m_r; ++t) {
      rh[t][0] = static_cast<float>(in.number());
      rh[t][1] = static_cast<float>(in.number());
    }
    in.expect("robot_goal");
    auto robot_goal = torch::empty({2}, torch::kFloat32);
    robot_goal[0] = static_cast<float>(in.number());
    robot_goal[1] = static_cast<float>(in.number());
    in.expect("peds");
    const int64_t n = in.count();
    const int64_t m = in.count();
    auto peds_history = torch::empty({n, m, 2}, torch::kFloat32);
    auto peds_mask = torch::empty({n, m}, torch::kBool);
    auto ph = peds_history.accessor<float, 3>();
    auto pm = peds_mask.accessor<bool, 2>();
    for (int64_t i = 0; i < n; ++i) {
      for (int64_t t = 0; t < m; ++t) {
        ph[i][t][0] = static_cast<float>(in.number());
        ph[i][t][1] = static_cast<float>(in.number());
        pm[i][t] = in.number() != 0.0;
      }
    }

    torch::jit::script::Module planner = torch::jit::load(argv[1]);
    planner.eval();
    torch::NoGradGuard no_grad;
    std::vector<torch::jit::IValue> inputs{robot_history, robot_goal, peds_history, peds_mask};
    if (!in.done()) {
      in.expect("peds_radius");
      auto radius = torch::empty({n}, torch::kFloat32);
      for (int64_t i = 0; i < n; ++i) radius[i] = static_cast<float>(in.number());
      inputs.push_back(radius);
    }
    const auto out = planner.forward(inputs).toTuple();
    const auto& el = out->elements();
    const auto velocity = el.at(0).toTensor();
    const int64_t robot_basis = el.at(2).toTensor().item<int64_t>();
    const auto ped_bases = el.at(3).toTensor();
    const double score = el.at(4).toTensor().item<double>();
    const bool feasible = el.at(5).toTensor().item<bool>();
    const double risk = el.at(6).toTensor().item<double>();

    std::printf("velocity %.9g %.9g\n", velocity[0].item<double>(), velocity[1].item<double>());
    std::printf("robot_basis %lld\n", static_cast<long long>(robot_basis));
    std::printf("ped_bases");
    for (int64_t i = 0; i < ped_bases.size(0); ++i) std::printf(" %lld", static_cast<long long>(ped_bases[i].item<int64_t>()));
    std::printf("\nscore %.9g\n", score);
    std::printf("feasible %d risk %.9g\n", feasible ? 1 : 0, risk);
    std::printf("horizon %lld dt %.9g\n", static_cast<long long>(planner.attr("horizon").toInt()),
                planner.attr("dt").toDouble());
  } catch (const std::exception& e) {
    std::cerr << "plan_scene: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
