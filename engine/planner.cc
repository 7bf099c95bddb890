#include "engine/planner.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>

#include "engine/config_yaml.h"
#include "geometry/error.h"
#include "geometry/spatial_index.h"
#include "kernels/collision.h"
#include "kernels/projection.h"
#include "kernels/sampler.h"

namespace tongs {

// ----------------------------------------------------------------------------------------------
// Config

void ModelConfig::Validate(std::string_view p) const {
  TONGS_CHECK(path.empty() || gpd_params_dir.empty(), p, "path and ", p,
              "gpd_params_dir are exclusive, got both '", path, "' and '", gpd_params_dir, "'");
}

void CapacityConfig::Validate(std::string_view p) const {
  TONGS_CHECK(max_points >= 1 && max_points <= 50'000'000, p, "max_points must be in [1, 50000000], got ",
              max_points);
  TONGS_CHECK(max_scored >= 1 && max_scored <= 1'000'000, p, "max_scored must be in [1, 1000000], got ", max_scored);
}

PlannerConfig PlannerConfig::ForMode(Mode mode) {
  PlannerConfig c;
  c.mode = mode;
  c.preprocess = PreprocessConfigFor(mode == Mode::kGpd ? PreprocessMode::kGpd : PreprocessMode::kImproved);
  c.candidates = CandidateConfigFor(mode == Mode::kGpd ? CandidateMode::kGpd : CandidateMode::kImproved);
  if (mode == Mode::kGpd) {
    // GPD's cfg/eigen_params.cfg: 30 samples, top 5 grasps, clustering off (SPEC (e)).
    c.candidates.sampler.num_samples = 30;
    c.selection.strategy = SelectionStrategy::kGpd;
    c.selection.num_output = 5;
  } else {
    c.candidates.sampler.num_samples = 30;
    c.selection.strategy = SelectionStrategy::kNeighbour;
  }
  return c;
}

void PlannerConfig::Validate() const {
  TONGS_CHECK(threads >= 0 && threads <= 1024, "threads must be in [0, 1024], got ", threads);
  TONGS_CHECK(image_neighbourhood_m > 0 && image_neighbourhood_m <= 1.0,
              "image_neighbourhood_m must be in (0, 1], got ", image_neighbourhood_m);
  capacity.Validate("capacity.");
  preprocess.Validate("preprocess.");
  candidates.Validate("candidates.");
  encoder.Validate("encoder.");
  model.Validate("model.");
  selection.Validate("selection.");
}

namespace {
struct ModeOnly {
  Mode mode = Mode::kImproved;
  template <class V>
  void VisitFields(V& v) {
    v.Enum("mode", mode, kModeNames);
  }
};
}  // namespace

PlannerConfig ParseConfig(const std::string& text, const std::string& source, const Mode* force_mode) {
  // Pass 1: the mode alone selects the defaults; pass 2 applies every key on top of them.
  ModeOnly probe;
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InvalidInput(source, ": YAML parse error at line ", e.mark.line + 1, ": ", e.msg);
  }
  {
    config::YamlReader r(root, "");
    probe.VisitFields(r);
  }
  const Mode mode = force_mode ? *force_mode : probe.mode;
  PlannerConfig cfg = PlannerConfig::ForMode(mode);
  try {
    config::ReadYaml(text, cfg, source);
  } catch (const Error& e) {
    throw InvalidInput(source == "config" || source == "defaults" ? "" : source + ": ", e.what());
  }
  cfg.mode = mode;
  cfg.Validate();
  return cfg;
}

PlannerConfig LoadConfigFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot read config ", path);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ParseConfig(ss.str(), path);
}

std::string DumpConfig(const PlannerConfig& cfg) { return config::WriteYaml(cfg); }

// ----------------------------------------------------------------------------------------------
// Workspace: every buffer plan() touches, allocated in the constructor (or grown once by the
// first frames that exceed a first guess, e.g. neighbour lists), then reused.

namespace {

/// Per-row neighbour lists in CSR form (GPD's image neighbourhood, nearest first).
struct Csr {
  std::vector<uint32_t> offsets, indices;
  void Clear() {
    offsets.clear();
    offsets.push_back(0);
    indices.clear();
  }
  void Close() { offsets.push_back(static_cast<uint32_t>(indices.size())); }
  NeighbourLists view() const { return {offsets, indices}; }
};

LeNet LoadModel(const ModelConfig& m) {
  if (!m.path.empty()) return LeNet::FromFile(m.path);
  if (!m.gpd_params_dir.empty()) return LeNet::FromGpdParams(m.gpd_params_dir);
  const std::span<const uint8_t> embedded = EmbeddedDefaultModel();
  if (embedded.empty())
    throw InvalidInput("model.path is empty and this build embeds no default model (models/default.tnn)");
  return LeNet(ParseWeights(embedded, "embedded default model"));
}

constexpr std::size_t kChunkSamples = 64;   ///< largest candidate chunk (samples) under a deadline
constexpr std::size_t kChunkImages = 256;   ///< images per encode+score chunk (the image buffer)

// Sizes the chunks of one stage under a deadline so that the stage ends in time: the next chunk
// takes as many items (samples, images) as the measured cost per item says fit in half of the
// time left. A chunk may then cost twice its estimate (a small chunk splits worse over the
// threads, samples differ in neighbours and hands, the host is loaded) and still end before the
// deadline; the chunks shrink towards it, and the stage stops when not one more item fits
// (Next() == 0). The cost per item is the time of the chunks over their items (a throughput:
// the few items of the last, small chunks weigh little), this call's together with the earlier
// calls' (a Planner plans one kind of scene), those halved in weight at every call; before any
// chunk, a small first chunk measures it.
class DeadlineChunks {
 public:
  DeadlineChunks(std::size_t first, std::size_t max) : first_(first), max_(max) {}

  void Begin() {
    start_ = Clock::now();
    past_ms_ = 0.5 * past_ms_ + ms_;
    past_items_ = 0.5 * past_items_ + items_;
    ms_ = 0;
    items_ = 0;
  }
  /// Items of the next chunk; 0: stop.
  std::size_t Next(const Deadline& dl) const {
    if (dl.never()) return max_;
    const double per = ms_per_item();
    if (per <= 0) return first_;
    const double fit = 0.5 * dl.RemainingMs() / per;
    if (fit >= static_cast<double>(max_)) return max_;
    return fit >= 1 ? static_cast<std::size_t>(fit) : 0;
  }
  void Done(std::size_t items) {
    const Clock::time_point now = Clock::now();
    ms_ += std::chrono::duration<double, std::milli>(now - start_).count();
    items_ += static_cast<double>(items);
    start_ = now;
  }
  /// Measured cost per item [ms]; 0 before any chunk.
  double ms_per_item() const {
    const double n = past_items_ + items_;
    return n > 0 ? (past_ms_ + ms_) / n : 0.0;
  }

 private:
  std::size_t first_, max_;
  Clock::time_point start_{};
  double ms_ = 0, items_ = 0;            // this call's chunks: time [ms], items
  double past_ms_ = 0, past_items_ = 0;  // the earlier calls', halved at every call
};

}  // namespace

struct Planner::Workspace final : NeighbourScorer {
  explicit Workspace(const PlannerConfig& c);

  // Scratch of one candidate re-check (Recheck).
  struct RecheckScratch {
    std::vector<uint32_t> hand_idx;
    std::vector<float> col[4], slab[3], sx, sy, scx, label[6];  // neighbourhood dx dy dz + crop scratch; slab xyz
    std::vector<uint32_t> scidx, slab_idx;
  };

  void LoadInput(const Observation& obs);
  void Candidates(const Deadline& deadline, Result& r);
  void BuildNeighbourLists(const CandidateBatch& b, std::size_t begin, std::size_t end, bool per_candidate, Csr& out);
  void EncodeAndScore(CandidateBatch& b, std::size_t begin, std::size_t end, const Csr& lists, bool per_candidate,
                      StageTimes* times = nullptr);
  // HCR'18 §3.3 steps 3-4: candidates generated around clusters are collision-checked with the
  // grid search's kernel (their finger placement and approach depth are decided anew for the
  // perturbed frame), then encoded and scored like the originals.
  void CheckAndScore(CandidateBatch& x) override;
  bool Recheck(CandidateBatch& x, std::size_t i, RecheckScratch& s);

  PlannerConfig cfg;
  Executor exec;
  LeNet net;
  Cloud cloud;
  PreprocessWorkspace pre;
  SamplerWorkspace sampler;
  std::vector<uint32_t> samples;
  CandidateWorkspace cand_ws;
  CandidateBatch cands, chunk;
  EncoderWorkspace enc_ws;
  std::vector<HandPose> poses;
  ImageBatch images;
  std::vector<float> scores;
  LeNetWorkspace nn_ws;
  SelectionWorkspace sel_ws;
  Csr nbr, extra_nbr;
  // Neighbour-list rows as (d2, index) keys, filled in parallel and then joined into a Csr; their
  // capacities persist (no thread-local scratch, whose growth would depend on TBB's scheduling).
  // Row j is always sample j's (or generated candidate j's), however a deadline cuts the chunks,
  // so after warm-up no row meets a longer list than it has held.
  std::vector<std::vector<uint64_t>> rows;
  std::vector<RecheckScratch> recheck;  // one per parallel chunk of generated candidates
  HandSearchParams hand_params;
  SupportPlane plane;
  Vec3f viewpoint = Vec3f::Zero();
  Precision precision = Precision::kFp32;  ///< cfg.model.precision resolved for this CPU
  uint64_t seed = 0;                       ///< of the current plan() call (its own or cfg.seed)
  Deadline deadline = Deadline::Never();  ///< of the current plan() call (CheckAndScore stops at it)
  // Chunk sizes under a deadline, by each stage's measured cost (samples, images, extra images).
  DeadlineChunks sample_chunks{4, kChunkSamples}, image_chunks{8, kChunkImages}, extra_chunks{2, kChunkImages};
  double cands_per_sample = 0;  ///< valid candidates per sample of the last call
  bool extras_cut = false;                 ///< CheckAndScore left generated candidates unscored
  Result result;
};

Planner::Workspace::Workspace(const PlannerConfig& c)
    : cfg(c), exec(c.threads == 1 ? Backend::kSerial : Backend::kTbb, c.threads), net(LoadModel(c.model)) {
  const auto max_points = static_cast<std::size_t>(cfg.capacity.max_points);
  const auto max_samples = static_cast<std::size_t>(cfg.candidates.sampler.num_samples);
  const std::size_t max_cands = cfg.candidates.max_candidates();
  const std::size_t max_scored = std::min(max_cands, static_cast<std::size_t>(cfg.capacity.max_scored));
  const std::size_t max_extra = cfg.selection.MaxExtraCandidates();
  const std::size_t max_images = std::max(std::min(max_scored, kChunkImages), std::min(max_extra, kChunkImages));
  cloud.Reserve(max_points);
  cloud.viewpoints.reserve(1);
  pre.Reserve(cfg.preprocess, max_points, exec.threads());
  sampler.Reserve(max_points);
  samples.resize(max_samples);
  cand_ws.Reserve(cfg.candidates, max_points, exec.threads());
  cands.Reserve(max_cands);
  chunk.Reserve(std::min(max_samples, kChunkSamples) * static_cast<std::size_t>(cfg.candidates.grid.num_cells()));
  enc_ws.Reserve(cfg.encoder, std::max(1, exec.threads()));
  enc_ws.ReserveCandidates(max_images, std::max(max_samples, max_extra));
  poses.reserve(max_images);
  images.Reserve(max_images);
  scores.resize(max_images);
  nn_ws.Reserve(max_images, exec.threads());
  sel_ws.Reserve(cfg.selection, max_cands);
  // Neighbour lists: a first guess (a tabletop image neighbourhood holds a few thousand points);
  // they grow during the first frames if needed and are then reused.
  nbr.offsets.reserve(max_samples + 1);
  nbr.indices.reserve(max_samples * 4096);
  extra_nbr.offsets.reserve(max_extra + 1);
  extra_nbr.indices.reserve(max_extra * 4096);
  rows.resize(std::max(max_samples, max_extra));
  for (auto& row : rows) row.reserve(4096);
  recheck.resize(static_cast<std::size_t>(std::max(1, exec.threads())));
  precision = ResolvePrecision(cfg.model.precision);
  hand_params = MakeHandSearchParams(cfg.candidates.gripper, cfg.candidates.grid, cfg.candidates.collision,
                                     cfg.candidates.antipodal);
  result.grasps.reserve(static_cast<std::size_t>(cfg.selection.num_output));
}

void Planner::Workspace::LoadInput(const Observation& obs) {
  // API boundary (DESIGN.md "Errors"): bad input is an error result naming the field.
  const CloudView& v = obs.cloud;
  TONGS_CHECK(v.n > 0, "observation.cloud is empty");
  TONGS_CHECK(v.x && v.y && v.z, "observation.cloud has no point arrays");
  TONGS_CHECK(v.n <= static_cast<std::size_t>(cfg.capacity.max_points), "observation.cloud has ", v.n,
              " points, more than capacity.max_points = ", cfg.capacity.max_points);
  TONGS_CHECK(obs.viewpoint.allFinite(), "observation.viewpoint must be finite, got (", obs.viewpoint.x(), ", ",
              obs.viewpoint.y(), ", ", obs.viewpoint.z(), ")");
  cloud.Resize(v.n);
  std::memcpy(cloud.x.data(), v.x, v.n * sizeof(float));
  std::memcpy(cloud.y.data(), v.y, v.n * sizeof(float));
  std::memcpy(cloud.z.data(), v.z, v.n * sizeof(float));
  std::fill(cloud.view_index.begin(), cloud.view_index.begin() + static_cast<std::ptrdiff_t>(v.n), uint16_t{0});
  cloud.set_has_normals(false);
  cloud.viewpoints.assign(1, obs.viewpoint);
  viewpoint = obs.viewpoint;
  // Non-finite points: preprocessing's first pass drops and counts them (plan() reports a cloud
  // without any).
}

void Planner::Workspace::Candidates(const Deadline& dl, Result& r) {
  // HCR'18 §3.2.1: uniform (GPD) or attentional sampling.
  std::size_t ns = 0;
  {
    ScopedStage t(r.times, Stage::kSample);
    ns = SampleIndices(cfg.candidates.sampler, cloud.view(), plane, seed, sampler,
                       std::span<uint32_t>(samples.data(), samples.size()));
    r.stats.samples = ns;
  }
  // HCR'18 §3.2.2-3.2.4: frames, 2D/3D grid search, collision, approach depth, projection.
  // Without a deadline one call covers every sample; with one, chunks of samples sized to fit
  // the time left (DeadlineChunks), and the candidates of finished chunks are kept.
  ScopedStage t(r.times, Stage::kGridSearch);
  const std::span<const uint32_t> all(samples.data(), ns);
  CandidateStats st;
  if (dl.never()) {
    GenerateCandidatesAt(cfg.candidates, cloud.view(), plane, all, exec, cand_ws, cands, &st);
    r.stats.projected = st.projected;
    if (ns > 0) cands_per_sample = static_cast<double>(st.valid) / static_cast<double>(ns);
  } else {
    cands.Resize(0);
    // The neighbour index first (no samples): it is per frame, not per chunk of samples.
    GenerateCandidatesAt(cfg.candidates, cloud.view(), plane, all.subspan(0, 0), exec, cand_ws, chunk, &st);
    sample_chunks.Begin();
    // Every sample's candidates are encoded and scored after this stage: it takes no more
    // samples than the cost of all three (from the earlier calls) says fit in the time left,
    // with room to spare (x1.5: a sample's grid search costs ~1 % of scoring its candidates, so
    // a few samples too many cost little, too few leave the scoring idle); the chunks inside
    // that are sized by the grid search's own cost.
    const double per_sample = sample_chunks.ms_per_item() + cands_per_sample * image_chunks.ms_per_item();
    const double fit = per_sample > 0 ? 1.5 * dl.RemainingMs() / per_sample : static_cast<double>(ns);
    // At least one sample while its grid search fits: a part of its candidates may still be scored.
    const std::size_t take = fit >= static_cast<double>(ns) ? ns
                             : fit >= 1                   ? static_cast<std::size_t>(fit)
                                                          : std::min<std::size_t>(ns, 1);
    if (take < ns) r.partial = true;
    std::size_t valid = 0;
    for (std::size_t b = 0, e = 0; b < take; b = e) {
      const std::size_t want = std::min(sample_chunks.Next(dl), take - b);
      if (want == 0 || dl.Expired()) {
        r.partial = true;
        break;
      }
      e = b + want;
      GenerateCandidatesAt(cfg.candidates, cloud.view(), plane, all.subspan(b, e - b), exec, cand_ws, chunk, &st,
                           /*reuse_index=*/true);
      sample_chunks.Done(e - b);
      valid += st.valid;
      r.stats.projected += st.projected;
      const std::size_t at = cands.size;
      cands.Resize(at + chunk.size);
      for (std::size_t i = 0; i < chunk.size; ++i) {
        cands.CopyFrom(at + i, chunk, i);
        cands.sample_index[at + i] += static_cast<uint32_t>(b);
      }
      cands_per_sample = static_cast<double>(valid) / static_cast<double>(e);
    }
  }
  // Keep every valid candidate up to the scoring capacity (ordered by sample, then grid cell).
  std::size_t k = 0;
  for (std::size_t i = 0; i < cands.size && k < static_cast<std::size_t>(cfg.capacity.max_scored); ++i)
    if (cands.flags[i] & cand::kValid) {
      if (k != i) cands.CopyFrom(k, cands, i);
      ++k;
    }
  cands.Resize(k);
  r.stats.candidates = k;
}

void Planner::Workspace::BuildNeighbourLists(const CandidateBatch& b, std::size_t begin, std::size_t end,
                                             bool per_candidate, Csr& out) {
  // Row j: the image neighbourhood (GPD SPEC (c): 0.10 m, nearest first) of sample j, or of
  // candidate j for generated candidates, whose sample points moved. Only rows of candidates in
  // [begin, end) are filled; the others stay empty.
  // The searches (a sort of a few thousand points each) run in parallel into per-row buffers,
  // joined in row order afterwards: the lists do not depend on the thread count.
  const float radius = static_cast<float>(cfg.image_neighbourhood_m);
  const std::size_t n_rows = per_candidate ? b.size : samples.size();
  const std::size_t first = per_candidate ? begin : (begin < end ? b.sample_index[begin] : 0);
  const std::size_t last = per_candidate ? end : (begin < end ? b.sample_index[end - 1] + std::size_t{1} : 0);
  TONGS_CHECK(last <= rows.size(), "planner: ", last, " neighbour rows > workspace ", rows.size());
  exec.ForEach(last - first, 1, [&](std::size_t rb, std::size_t re) {
    for (std::size_t r = rb; r < re; ++r) {
      const std::size_t row = first + r;
      std::size_t i = row;  // per candidate: the candidate itself
      if (!per_candidate) {
        // The first candidate of sample `row` in [begin, end), if any (candidates are ordered by sample).
        const uint32_t* at = std::lower_bound(b.sample_index.data() + begin, b.sample_index.data() + end,
                                              static_cast<uint32_t>(row));
        i = static_cast<std::size_t>(at - b.sample_index.data());
        if (i == end || b.sample_index[i] != row) {
          rows[row].clear();
          continue;
        }
      }
      pre.index.SortedRadiusKeys(Vec3f(b.sx[i], b.sy[i], b.sz[i]), radius, rows[row]);  // nearest first
    }
  });
  out.Clear();
  for (std::size_t r = 0; r < n_rows; ++r) {
    if (r >= first && r < last) {
      for (const uint64_t key : rows[r]) out.indices.push_back(static_cast<uint32_t>(key));
    }
    out.Close();
  }
}

void Planner::Workspace::EncodeAndScore(CandidateBatch& b, std::size_t begin, std::size_t end, const Csr& lists,
                                        bool per_candidate, StageTimes* times) {
  const std::size_t n = end - begin;
  if (n == 0) return;
  std::optional<ScopedStage> stage;
  if (times) stage.emplace(*times, Stage::kEncode);
  poses.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    poses[i] = HandPoseFromBatch(b, begin + i);
    if (per_candidate) poses[i].sample_index = static_cast<uint32_t>(begin + i);
  }
  EncoderInputs in;
  in.cloud = cloud.view();
  in.neighbours = lists.view();
  in.viewpoint = viewpoint.cast<double>();
  EncodeImages(in, std::span<const HandPose>(poses.data(), n), cfg.encoder, enc_ws, exec, images);
  if (times) {
    stage.reset();
    stage.emplace(*times, Stage::kScore);
  }
  // HCR'18 §3.3: S_cnn from GPD's LeNet.
  ForwardBatch(net, images.data.data(), n, ImageBatch::kStride, scores.data(), nullptr, nn_ws, exec, precision);
  std::memcpy(b.score.data() + begin, scores.data(), n * sizeof(float));
}

bool Planner::Workspace::Recheck(CandidateBatch& x, std::size_t i, RecheckScratch& w) {
  const HandSearchParams& hp = hand_params;
  const Vec3f s(x.sx[i], x.sy[i], x.sz[i]);
  Mat3 R = x.rotation(i);
  // §3.2.3 holds for generated candidates too: none may approach from below.
  if (cfg.candidates.projection.enabled && plane.valid && ApproachesFromBelow(R, plane.normal_up.cast<double>()))
    return false;
  w.hand_idx.clear();
  pre.index.RadiusSearch(s, hp.reach_m, w.hand_idx);
  const std::size_t n = w.hand_idx.size(), cap = PadToBlock(n) + kSimdPad;
  for (auto* v : {&w.col[0], &w.col[1], &w.col[2], &w.col[3], &w.slab[0], &w.slab[1], &w.slab[2], &w.sx, &w.sy,
                  &w.scx, &w.label[0], &w.label[1], &w.label[2], &w.label[3], &w.label[4], &w.label[5]})
    if (v->size() < cap) v->resize(cap);
  if (w.scidx.size() < cap) w.scidx.resize(cap), w.slab_idx.resize(cap);
  for (std::size_t q = 0; q < n; ++q) {
    const uint32_t j = w.hand_idx[q];
    w.col[0][q] = cloud.x[j] - s.x();
    w.col[1][q] = cloud.y[j] - s.y();
    w.col[2][q] = cloud.z[j] - s.z();
  }
  const Neighbourhood nb{w.col[0].data(), w.col[1].data(), w.col[2].data(), w.hand_idx.data(), n};
  const HandAxes ax = ToHandAxes(R);
  const std::size_t m =
      CropToSlab(hp, ax.c, nb, w.col[3].data(), w.slab[0].data(), w.slab[1].data(), w.slab[2].data(),
                 w.slab_idx.data());
  const Neighbourhood sl{w.slab[0].data(), w.slab[1].data(), w.slab[2].data(), w.slab_idx.data(), m};
  HandScratch sc{w.sx.data(), w.sy.data(), w.scx.data(), w.scidx.data(),
                 {w.label[0].data(), w.label[1].data(), w.label[2].data(), w.label[3].data(), w.label[4].data(),
                  w.label[5].data()}};
  const HandResult hr = EvaluateHand(hp, ax, sl, cloud.nx.data(), cloud.ny.data(), cloud.nz.data(),
                                     MakeHandPlane(hp, plane, ax, s), sc);
  if (!(hr.flags & cand::kValid)) return false;
  x.bottom_m[i] = hr.bottom_m;
  x.top_m[i] = hr.top_m;
  x.center_m[i] = static_cast<float>(hr.center_m);
  x.width_m[i] = hr.width_m;
  x.depth_m[i] = static_cast<float>(hp.top_d[hr.step] - hp.hand.init_bite_m);
  const Vec3 palm = s.cast<double>() + R * Vec3(hr.bottom_m, hr.center_m, 0.0);
  x.px[i] = static_cast<float>(palm.x());
  x.py[i] = static_cast<float>(palm.y());
  x.pz[i] = static_cast<float>(palm.z());
  x.flags[i] = static_cast<uint8_t>((x.flags[i] & (cand::kNeighbour | cand::kClusterMean)) | hr.flags);
  return true;
}

void Planner::Workspace::CheckAndScore(CandidateBatch& x) {
  // Collision-check the generated candidates, then encode and score them, in chunks: one chunk
  // without a deadline, chunks sized to fit the time left under one (the candidates the deadline
  // leaves unchecked drop out: not valid). The check runs one part per thread, each with its own
  // scratch; every candidate writes only its own slot.
  extra_chunks.Begin();
  for (std::size_t b = 0, e = 0; b < x.size; b = e) {
    const std::size_t want = extra_chunks.Next(deadline);
    if (want == 0 || deadline.Expired()) {
      for (std::size_t i = b; i < x.size; ++i) x.flags[i] &= static_cast<uint8_t>(~cand::kValid);
      extras_cut = true;
      break;
    }
    e = std::min(x.size, b + want);
    const std::size_t parts = recheck.size();
    const std::size_t grain = std::max<std::size_t>(1, (e - b + parts - 1) / parts);
    exec.ForEach(e - b, grain, [&](std::size_t pb, std::size_t pe) {
      RecheckScratch& s = recheck[pb / grain];
      for (std::size_t i = b + pb; i < b + pe; ++i)
        if (!Recheck(x, i, s)) x.flags[i] &= static_cast<uint8_t>(~cand::kValid);
    });
    BuildNeighbourLists(x, b, e, /*per_candidate=*/true, extra_nbr);
    EncodeAndScore(x, b, e, extra_nbr, /*per_candidate=*/true);
    extra_chunks.Done(e - b);
  }
  for (std::size_t i = 0; i < x.size; ++i) result.stats.extra_scored += (x.flags[i] & cand::kValid) ? 1 : 0;
}

// ----------------------------------------------------------------------------------------------
// Planner

Planner::Planner(const PlannerConfig& config) {
  config.Validate();
  ws_ = std::make_unique<Workspace>(config);
}
Planner::~Planner() = default;
Planner::Planner(Planner&&) noexcept = default;
Planner& Planner::operator=(Planner&&) noexcept = default;

const PlannerConfig& Planner::config() const noexcept { return ws_->cfg; }
Precision Planner::precision() const noexcept { return ws_->precision; }
int Planner::threads() const noexcept { return ws_->cfg.threads == 1 ? 1 : ws_->exec.threads(); }
const Cloud& Planner::processed_cloud() const noexcept { return ws_->cloud; }
const CandidateBatch& Planner::candidates() const noexcept { return ws_->cands; }

const Result& Planner::plan(const Observation& obs, Deadline deadline) { return plan(obs, ws_->cfg.seed, deadline); }

const Result& Planner::plan(const Observation& obs, uint64_t seed, Deadline deadline) {
  Workspace& w = *ws_;
  w.seed = seed;
  Result& r = w.result;
  r.times.Reset();
  r.times.call_start = Clock::now();
  r.stats = {};
  r.partial = false;
  r.grasps.clear();
  r.plane = {};
  w.cands.Resize(0);
  auto finish = [&]() -> const Result& {
    r.times.total_ms = std::chrono::duration<double, std::milli>(Clock::now() - r.times.call_start).count();
    return r;
  };
  {
    ScopedStage t(r.times, Stage::kInput);
    w.LoadInput(obs);
    r.stats.points_in = obs.cloud.n;
  }
  PreprocessCounts counts;
  bool stopped = false;  // the deadline passed inside preprocessing
  {
    // HCR'18 §3.1: crop, voxel grid, outliers, support plane found and removed, normals.
    ScopedStage t(r.times, Stage::kPreprocess);
    const Clock::time_point pre_start = Clock::now();
    const PreprocessResult pr = Preprocess(w.cloud, w.cfg.preprocess, w.exec, w.pre, deadline);
    // Its steps that ran, one after the other from the start, for the trace.
    const double step_ms[] = {pr.times.crop_ms, pr.times.voxel_ms, pr.times.outliers_ms, pr.times.plane_ms,
                              pr.times.normals_ms};
    Clock::time_point at = pre_start;
    for (uint8_t k = 0; k < std::size(step_ms); ++k) {
      if (step_ms[k] <= 0) continue;
      const Clock::time_point end = at + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(step_ms[k]));
      r.times.Add(Stage::kPreprocess, at, end, static_cast<uint8_t>(k + 1));
      at = end;
    }
    counts = pr.counts;
    stopped = pr.stopped;
    if (stopped) w.cloud.Resize(0);  // half-preprocessed: nothing of it is usable (processed_cloud() is empty)
    w.plane.valid = pr.plane.found;
    w.plane.normal_up = pr.plane.normal;
    w.plane.offset_m = pr.plane.offset_m;
    r.plane = w.plane;
    r.stats.plane_found = pr.plane.found;
    r.stats.points_kept = w.cloud.size();
    r.stats.plane_removed = pr.plane.found && w.cfg.preprocess.plane.remove;
  }
  TONGS_CHECK(counts.finite > 0, "observation.cloud has no finite point (", r.stats.points_in,
              " points, all NaN or Inf)");
  const WorkspaceConfig& box = w.cfg.preprocess.workspace;
  TONGS_CHECK(counts.cropped > 0, "observation.cloud: no point inside preprocess.workspace (", r.stats.points_in,
              " points; box x (", box.min_x, ", ", box.max_x, "), y (", box.min_y, ", ", box.max_y, "), z (", box.min_z,
              ", ", box.max_z, "))");
  if (stopped) {
    r.partial = true;
    return finish();
  }
  if (w.cloud.empty()) return finish();  // e.g. only the support plane was in view: nothing to grasp
  if (deadline.Expired()) {
    r.partial = true;
    return finish();
  }
  w.Candidates(deadline, r);

  // GPD's 15-channel images and LeNet scores, in chunks so that a deadline can stop between them
  // (sized to fit the time left, DeadlineChunks). Chunks end at a sample boundary where one lies
  // inside: the hands of one sample share its neighbour list and shadow (kernels/image_encoder.h),
  // which a split would compute twice.
  std::size_t scored = 0;
  w.image_chunks.Begin();
  for (std::size_t b = 0, e = 0; b < w.cands.size; b = e) {
    const std::size_t want = w.image_chunks.Next(deadline);
    if (want == 0 || deadline.Expired()) {
      r.partial = true;
      break;
    }
    e = std::min(w.cands.size, b + want);
    std::size_t f = e;
    while (e < w.cands.size && f > b && w.cands.sample_index[f] == w.cands.sample_index[f - 1]) --f;
    if (f > b) e = f;
    {
      ScopedStage t(r.times, Stage::kEncode);
      w.BuildNeighbourLists(w.cands, b, e, /*per_candidate=*/false, w.nbr);
    }
    w.EncodeAndScore(w.cands, b, e, w.nbr, /*per_candidate=*/false, &r.times);
    w.image_chunks.Done(e - b);
    scored = e;
  }
  w.cands.Resize(scored);
  r.stats.scored = scored;
  {
    // HCR'18 §3.3 (or GPD's selection); no generated candidates once the deadline has passed.
    ScopedStage t(r.times, Stage::kSelect);
    const bool late = deadline.Expired();
    r.partial |= late;
    w.deadline = deadline;
    w.extras_cut = false;
    SelectGrasps(w.cands, w.cfg.selection, late ? nullptr : &w, w.sel_ws, r.grasps);
    r.partial |= w.extras_cut;
  }
  return finish();
}

}  // namespace tongs
