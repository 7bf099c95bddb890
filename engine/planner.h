// tongs::Planner — the public API: one depth view in, ranked 6-DoF grasps out.
//
//   PlannerConfig cfg = PlannerConfig::ForMode(Mode::kImproved);
//   Planner planner(cfg);                              // validates, preallocates the Workspace
//   const Result& r = planner.plan(obs, Deadline::In(30));
//   for (const Grasp& g : r.grasps) ...                // best first
//
// plan() is one short function of named stages, each tagged with the paper section it
// implements (STYLE.md §2). After the first call on a given input size, plan() performs no heap
// allocation: every buffer lives in the Workspace, sized from config capacities. With a deadline,
// stages check the clock between chunks and the call returns the best grasps found so far with
// Result::partial set. The whole Result is bit-identical for 1 and N threads.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "engine/deadline.h"
#include "engine/selection.h"
#include "engine/types.h"
#include "geometry/cloud.h"
#include "geometry/config_fields.h"
#include "geometry/preprocess.h"
#include "kernels/candidates.h"
#include "kernels/image_encoder.h"
#include "nn/lenet.h"

namespace tongs {

/// "gpd": the original GPD/GPG behaviour (its intended behaviour, not its defects); "improved":
/// every change of HCR'18. Mode selects the defaults of every component; fields set explicitly in
/// YAML or code override them (ablations).
enum class Mode { kGpd, kImproved };
inline constexpr EnumEntry<Mode> kModeNames[] = {{"gpd", Mode::kGpd}, {"improved", Mode::kImproved}};

/// Where the network weights come from.
struct ModelConfig {
  std::string path;                      ///< tongs weight file (.tnn); empty: the embedded default model
  std::string gpd_params_dir;            ///< alternatively GPD's params directory (8 .bin files)
  /// Scoring arithmetic. auto = int8_full where the CPU runs AVX-512 VNNI (~2.6x fp32's images/s,
  /// ranks real candidates like fp32: tests/engine/precision_agreement_test.cc, nn/README.md),
  /// fp32_winograd elsewhere (~2-3x fp32 on AVX2, scores within ~5e-6 of fp32). fp32 is the
  /// reference (GPD conformance). For results bit-identical across hosts, name fp32 or int8_full
  /// explicitly (int8_full gives the same bits on VNNI, AVX2 and portable CPUs).
  Precision precision = Precision::kAuto;
  template <class V>
  void VisitFields(V& v) {
    v("path", path);
    v("gpd_params_dir", gpd_params_dir);
    v.Enum("precision", precision, kPrecisionNames);
  }
  void Validate(std::string_view prefix) const;
};

/// Capacities of the Workspace (allocated once in the constructor).
struct CapacityConfig {
  int max_points = 1'000'000;  ///< input points accepted by plan() (a 1080p depth image is 2.07 M)
  int max_scored = 4096;       ///< candidates encoded and scored per call (best kept by grid order)
  template <class V>
  void VisitFields(V& v) {
    v("max_points", max_points);
    v("max_scored", max_scored);
  }
  void Validate(std::string_view prefix) const;
};

struct PlannerConfig {
  Mode mode = Mode::kImproved;
  int threads = 0;        ///< worker threads: 0 = all cores, 1 = serial backend []
  uint64_t seed = 0;      ///< frame seed for sampling and shadows; same seed, same result
  double image_neighbourhood_m = 0.10;  ///< radius of the image neighbourhood (GPD SPEC (c)) [m]
  CapacityConfig capacity;
  PreprocessConfig preprocess;   ///< HCR'18 §3.1
  CandidateConfig candidates;    ///< HCR'18 §3.2
  ImageEncoderConfig encoder;    ///< GPD's 15-channel images
  ModelConfig model;             ///< LeNet weights
  SelectionConfig selection;     ///< HCR'18 §3.3

  /// The defaults of a mode: GPD's values for kGpd, the paper's for kImproved.
  static PlannerConfig ForMode(Mode mode);

  template <class V>
  void VisitFields(V& v) {
    v.Enum("mode", mode, kModeNames);
    v("threads", threads);
    v("seed", seed);
    v("image_neighbourhood_m", image_neighbourhood_m);
    v("capacity", capacity);
    v("preprocess", preprocess);
    v("candidates", candidates);
    v("encoder", encoder);
    v("model", model);
    v("selection", selection);
  }
  /// Throws tongs::Error(kInvalidInput) naming the first bad field and its value.
  void Validate() const;
};

/// Reads YAML: `mode` is read first and selects the defaults; every other key overrides them.
/// Unknown keys, wrong types and invalid values are errors naming the dotted field.
PlannerConfig LoadConfigFile(const std::string& path);
/// `force_mode` (optional) replaces the YAML's mode, e.g. from --mode.
PlannerConfig ParseConfig(const std::string& yaml_text, const std::string& source = "config",
                          const Mode* force_mode = nullptr);
/// The effective config as YAML (`tongs config --dump`); ParseConfig(DumpConfig(c)) == c.
std::string DumpConfig(const PlannerConfig& cfg);

/// One observation: a cloud in the base frame and where it was seen from.
struct Observation {
  CloudView cloud;                  ///< points [m] (normals ignored: the planner estimates them)
  Vec3f viewpoint = Vec3f::Zero();  ///< camera origin in the base frame [m]
};

/// Counts of one call, for traces, benches and sanity checks.
struct PlanStats {
  std::size_t points_in = 0;          ///< points given
  std::size_t points_kept = 0;        ///< after preprocessing (§3.1)
  bool plane_found = false;           ///< support plane detected
  bool plane_removed = false;         ///< and its points removed (improved mode)
  std::size_t samples = 0;            ///< samples drawn (§3.2.1)
  std::size_t candidates = 0;         ///< valid candidates after collision/depth (§3.2.2–3.2.4)
  std::size_t projected = 0;          ///< of which projected (§3.2.3)
  std::size_t scored = 0;             ///< images encoded and scored
  std::size_t extra_scored = 0;       ///< neighbour/mean candidates scored in selection (§3.3)
};

struct Result {
  std::vector<Grasp> grasps;  ///< ranked, best first (capacity reserved once)
  StageTimes times;           ///< per-stage wall times of this call
  PlanStats stats;
  SupportPlane plane;         ///< the support plane found (or invalid)
  bool partial = false;       ///< the deadline cut the pipeline short; grasps are the best so far
};

class Planner {
 public:
  /// Validates the config (throws tongs::Error naming the field), loads the model, and
  /// preallocates the Workspace.
  explicit Planner(const PlannerConfig& config);
  ~Planner();
  Planner(Planner&&) noexcept;
  Planner& operator=(Planner&&) noexcept;

  /// Plans grasps for one observation. Throws tongs::Error(kInvalidInput) for bad input (empty,
  /// too many points, no finite point, non-finite viewpoint); a cloud with nothing graspable is a
  /// valid, empty result. The returned reference stays valid until the next plan().
  const Result& plan(const Observation& obs, Deadline deadline = Deadline::Never());
  /// The same with this call's own seed for its random draws (sampling) instead of the config's
  /// `seed`: a caller that re-plans an unchanged scene (a retry after a failed grasp) passes a new
  /// one per frame, and one planner serves every frame.
  const Result& plan(const Observation& obs, uint64_t seed, Deadline deadline = Deadline::Never());

  const PlannerConfig& config() const noexcept;
  /// The scoring precision this planner runs (model.precision with auto resolved for this CPU).
  Precision precision() const noexcept;
  /// The worker threads it runs (threads: 0 resolved to the hardware's; 1 = the serial backend).
  int threads() const noexcept;
  /// The preprocessed cloud of the last call (base frame, with normals), e.g. for drawing.
  const Cloud& processed_cloud() const noexcept;
  /// The scored candidates of the last call (valid ones, with S_cnn).
  const CandidateBatch& candidates() const noexcept;

  struct Workspace;

 private:
  std::unique_ptr<Workspace> ws_;
};

/// The embedded default model (trained by the project's own pipeline, models/ in the source tree).
/// Returns an empty span when the build has none.
std::span<const uint8_t> EmbeddedDefaultModel();

}  // namespace tongs
