// tongs train: trains GPD's LeNet on a `tongs datagen` dataset with the project's PyTorch trainer
// (python/tongs_train, Debian's python3-torch on the CPU) and exports the project weight format.
//
//   tongs train --data data/train --out models/default.tnn [--max-minutes 38] [--seed 1]
//   tongs train --check-export MODEL --images X.u8 --scores-out S.f32
//
// --check-export is the C++ side of tests/python/test_train_export.py: it loads MODEL with the
// production loader (nn/lenet.h LoadWeightFile), scores raw uint8 CHW images (N x 54,000 bytes)
// with tongs' SIMD network (ForwardBatch, fp32) and writes N float32 scores; it also checks the
// SIMD scores against the scalar reference and prints the largest difference.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include <spawn.h>
#include <sys/wait.h>

#include "common.h"
#include "geometry/error.h"
#include "nn/lenet.h"

extern char** environ;

namespace tongs::cli {
namespace {

struct TrainFlags {
  std::vector<std::string> data;
  std::string model_out = "models/default.tnn";
  std::optional<int> epochs, batch;
  std::optional<double> max_minutes, val_fraction;
  std::string python = "/usr/bin/python3";
  std::string python_dir;
  std::vector<std::string> extra;
  // --check-export
  std::string check_export, images, scores_out;
};

// The source tree's python/ directory, from this file's compile-time path.
std::string DefaultPythonDir() {
  return (std::filesystem::path(__FILE__).parent_path().parent_path() / "python").string();
}

int CheckExport(const TrainFlags& t, bool json) {
  const LeNet net = LeNet::FromFile(t.check_export);
  std::ifstream in(t.images, std::ios::binary);
  if (!in) throw IoError("cannot read images '", t.images, "'");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  constexpr std::size_t kBytes = ImageBatch::kBytes;
  if (bytes.empty() || bytes.size() % kBytes != 0)
    throw InvalidInput("images '", t.images, "' has ", bytes.size(), " bytes, not a multiple of ", kBytes);
  const std::size_t n = bytes.size() / kBytes;
  std::vector<float> scores(n);
  LeNetWorkspace ws(n, 1);
  ForwardBatch(net, bytes.data(), n, kBytes, scores.data(), nullptr, ws, SerialExecutor());
  double max_ref_diff = 0;
  LeNetActivations act;
  for (std::size_t i = 0; i < n; ++i) {
    ForwardReference(net.weights(), bytes.data() + i * kBytes, act);
    max_ref_diff = std::max(max_ref_diff, static_cast<double>(std::abs(act.score - scores[i])) /
                                              std::max(1.0, static_cast<double>(std::abs(act.score))));
  }
  if (!t.scores_out.empty()) {
    std::ofstream out(t.scores_out, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(scores.data()), static_cast<std::streamsize>(n * sizeof(float)));
    if (!out) throw IoError("cannot write scores '", t.scores_out, "'");
  }
  if (json) {
    nlohmann::json j;
    j["model"] = t.check_export;
    j["images"] = n;
    j["max_rel_diff_simd_vs_reference"] = max_ref_diff;
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("tongs train --check-export: %s loads; %zu images scored; SIMD vs scalar reference max rel. diff %.3g\n",
                t.check_export.c_str(), n, max_ref_diff);
  }
  return 0;
}

int RunTrain(const CommonFlags& f, const TrainFlags& t) {
  if (!t.check_export.empty()) {
    if (t.images.empty()) throw InvalidInput("--check-export needs --images FILE");
    return CheckExport(t, f.json);
  }
  if (t.data.empty()) throw InvalidInput("tongs train needs --data DIR (a `tongs datagen` output)");
  const std::string pydir = t.python_dir.empty() ? DefaultPythonDir() : t.python_dir;
  if (!std::filesystem::exists(std::filesystem::path(pydir) / "tongs_train" / "train.py"))
    throw IoError("trainer not found in '", pydir, "' (pass --python-dir DIR)");
  std::vector<std::string> args = {t.python, "-m", "tongs_train", "--out", t.model_out};
  for (const std::string& d : t.data) {
    args.push_back("--data");
    args.push_back(d);
  }
  auto opt = [&](const char* name, const auto& v) {
    if (v) {
      args.push_back(name);
      std::ostringstream s;
      s << *v;
      args.push_back(s.str());
    }
  };
  opt("--seed", f.seed);
  opt("--threads", f.threads);
  opt("--epochs", t.epochs);
  opt("--batch", t.batch);
  opt("--max-minutes", t.max_minutes);
  opt("--val-fraction", t.val_fraction);
  for (const std::string& e : t.extra) args.push_back(e);

  // PYTHONPATH gains the trainer's directory; everything else is inherited.
  std::vector<std::string> env;
  const char* old = std::getenv("PYTHONPATH");
  env.push_back("PYTHONPATH=" + pydir + (old && *old ? ":" + std::string(old) : std::string()));
  for (char** e = environ; *e; ++e)
    if (std::string_view(*e).substr(0, 11) != "PYTHONPATH=") env.emplace_back(*e);
  std::vector<char*> argv, envp;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  pid_t pid = 0;
  if (posix_spawn(&pid, t.python.c_str(), nullptr, nullptr, argv.data(), envp.data()) != 0)
    throw IoError("cannot start '", t.python, "' (Debian: apt install python3-torch python3-numpy)");
  int status = 0;
  if (waitpid(pid, &status, 0) < 0) throw RuntimeError("waitpid failed for the trainer");
  if (!WIFEXITED(status)) throw RuntimeError("the trainer was killed (signal ", WTERMSIG(status), ")");
  const int rc = WEXITSTATUS(status);
  if (rc != 0) std::fprintf(stderr, "tongs train: the trainer exited with status %d\n", rc);
  return rc == 0 ? 0 : (rc == 2 ? 2 : 1);
}

Command RegisterTrain(CLI::App& root, CommonFlags& flags) {
  static TrainFlags t;
  CLI::App* sub = root.add_subcommand("train", "Train the grasp classifier on a datagen dataset (PyTorch, CPU)");
  AddCommonFlags(*sub, flags, kThreads | kSeed | kJson);
  sub->add_option("--data", t.data, "Dataset directory from `tongs datagen` (repeatable)");
  sub->add_option("--model-out,--model", t.model_out, "Exported weight file")->capture_default_str();
  sub->add_option("--epochs", t.epochs, "Maximum epochs")->check(CLI::PositiveNumber);
  sub->add_option("--batch", t.batch, "Mini-batch size")->check(CLI::PositiveNumber);
  sub->add_option("--max-minutes", t.max_minutes, "Wall-clock budget of training")->check(CLI::PositiveNumber);
  sub->add_option("--val-fraction", t.val_fraction, "Share of objects held out")->check(CLI::Range(0.01, 0.9));
  sub->add_option("--python", t.python, "Python interpreter with torch")->capture_default_str();
  sub->add_option("--python-dir", t.python_dir, "Directory holding tongs_train (default: the source tree)");
  sub->add_option("--trainer-arg", t.extra, "Extra argument passed to the trainer (repeatable)");
  sub->add_option("--check-export", t.check_export, "Score --images with this weight file through tongs' network");
  sub->add_option("--images", t.images, "--check-export: raw uint8 CHW images, N x 54000 bytes");
  sub->add_option("--scores-out", t.scores_out, "--check-export: write N float32 scores here");
  return {sub, [&flags] { return RunTrain(flags, t); }};
}

const Register kRegisterTrain(RegisterTrain);

}  // namespace
}  // namespace tongs::cli
