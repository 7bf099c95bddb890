// ForwardBatch performs no heap allocation once the workspace is sized (STYLE.md §8).
// This binary replaces the global operator new/delete with counting versions.
#include <gtest/gtest.h>

#include "conformance_data.h"
#include "geometry/exec.h"
#include "nn/lenet.h"

#include "support/count_allocs.h"

namespace tongs {
namespace {

TEST(LeNetWorkspaceAlloc, ForwardBatchDoesNotAllocateOnceSized) {
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
#else
  const auto& c = test::Conformance::Get();
  const LeNet net(c.weights);
  std::vector<float> scores(c.n), logits(2 * c.n);
  // 2 threads too: their fp32 ip1 runs over the workspace's shared group buffers.
  const Executor two(Backend::kTbb, 2);
  for (const Executor* exec : {&SerialExecutor(), &two}) {
    LeNetWorkspace ws(c.n, exec->threads());
    for (Precision p : {Precision::kFp32, Precision::kInt8, Precision::kInt8Full, Precision::kFp32Winograd}) {
      ForwardBatch(net, c.images.data.data(), c.n, ImageBatch::kStride, scores.data(), logits.data(), ws,
                   *exec, p);  // warm (first call may initialise dispatch tables)
      EXPECT_EQ(test::CountAllocations([&] {
                  ForwardBatch(net, c.images.data.data(), c.n, ImageBatch::kStride, scores.data(), logits.data(),
                               ws, *exec, p);
                }),
                0)
          << EnumName(kPrecisionNames, p) << ", " << exec->threads() << " thread(s)";
    }
  }
#endif
}

}  // namespace
}  // namespace tongs
