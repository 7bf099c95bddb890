#include "geometry/spatial_index.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <string>
#include <limits>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/error.h"
#include "geometry/random.h"

namespace tongs {
namespace {

// A synthetic scene: a noisy plane plus a sphere shell plus a few far outliers and NaNs.
Cloud SyntheticCloud(std::size_t n, uint64_t seed) {
  Cloud c(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float u = RandomUniform(seed, i, 0), v = RandomUniform(seed, i, 1);
    Vec3f p;
    if (i % 3 == 0) {
      p = {u * 0.6f - 0.3f, v * 0.6f - 0.3f, 0.002f * RandomNormal(seed, i, 2)};
    } else {
      const float th = 6.2831853f * u, ph = std::acos(2.0f * v - 1.0f);
      p = Vec3f(std::sin(ph) * std::cos(th), std::sin(ph) * std::sin(th), std::cos(ph)) * 0.05f +
          Vec3f(0.05f, -0.02f, 0.06f);
    }
    if (i % 997 == 5) p = {3.0f + u, -2.0f, 1.5f};                       // far outlier
    if (i % 1009 == 7) p.x() = std::numeric_limits<float>::quiet_NaN();  // dropped
    c.set_point(i, p);
  }
  return c;
}

TEST(SpatialIndex, RadiusMatchesBruteForceSynthetic) {
  const Cloud c = SyntheticCloud(20000, 11);
  for (float cell : {0.003f, 0.01f, 0.05f}) {
    SpatialIndex index;
    index.Build(c.view(), cell);
    EXPECT_EQ(index.size() + 20, c.size());  // 20 NaN points not indexed
    std::vector<uint32_t> got, ref;
    for (int s = 0; s < 100; ++s) {
      const std::size_t qi = RandomBelow(static_cast<uint32_t>(c.size()), 5, s);
      Vec3f q = c.point(qi);
      if (!q.allFinite()) q = Vec3f(0.01f, 0.0f, 0.0f);
      for (float r : {0.0f, 0.001f, 0.01f, 0.03f, 0.11f, 0.5f}) {
        got.clear();
        ref.clear();
        index.RadiusSearch(q, r, got);
        RadiusSearchBruteForce(c.view(), q, r, ref);
        ASSERT_EQ(got, ref) << "cell " << cell << " r " << r << " query " << qi;
      }
    }
  }
}

// ForEachRunInBox: the runs hold every point inside the box (a superset is allowed), each point
// at most once, runs in ascending stored position (the order the normals kernel relies on).
TEST(SpatialIndex, BoxRunsCoverTheBoxInStoredOrder) {
  const Cloud c = SyntheticCloud(20000, 13);
  for (float cell : {0.003f, 0.015f, 0.05f}) {
    SpatialIndex index;
    index.Build(c.view(), cell);
    const std::vector<uint32_t>& order = index.sorted_index();
    for (int s = 0; s < 200; ++s) {
      const std::size_t qi = RandomBelow(static_cast<uint32_t>(c.size()), 17, s);
      Vec3f q = c.point(qi);
      if (!q.allFinite()) q = Vec3f(0.01f, 0.0f, 0.0f);
      const float h = 0.002f + 0.08f * RandomUniform(19, s, 0);
      const Vec3f lo = q - Vec3f(h, 0.5f * h, 2.0f * h), hi = q + Vec3f(0.3f * h, h, h);
      std::vector<uint8_t> seen(c.size(), 0);
      std::size_t last_end = 0;
      bool first = true;
      index.ForEachRunInBox(lo, hi, [&](const float* px, const float*, const float*, std::size_t b, std::size_t e) {
        ASSERT_LT(b, e);
        if (!first) {
          ASSERT_LE(last_end, b);
        }
        first = false;
        last_end = e;
        for (std::size_t j = b; j < e; ++j) {
          ASSERT_EQ(px[j], c.x[order[j]]);
          ++seen[order[j]];
        }
      });
      for (std::size_t i = 0; i < c.size(); ++i) {
        ASSERT_LE(seen[i], 1);
        const Vec3f p = c.point(i);
        if (!p.allFinite()) continue;
        const bool inside = p.x() >= lo.x() && p.x() <= hi.x() && p.y() >= lo.y() && p.y() <= hi.y() &&
                            p.z() >= lo.z() && p.z() <= hi.z();
        if (inside) {
          ASSERT_EQ(seen[i], 1) << "cell " << cell << " point " << i;
        }
      }
    }
  }
}

TEST(SpatialIndex, SortedByDistanceAndDistances) {
  const Cloud c = SyntheticCloud(5000, 3);
  SpatialIndex index;
  index.Build(c.view(), 0.01f);
  const Vec3f q = c.point(1);
  std::vector<uint32_t> idx, by_index;
  std::vector<float> d2;
  index.RadiusSearch(q, 0.04f, idx, d2, /*sort_by_distance=*/true);
  index.RadiusSearch(q, 0.04f, by_index);
  ASSERT_EQ(idx.size(), by_index.size());
  ASSERT_FALSE(idx.empty());
  for (std::size_t j = 0; j < idx.size(); ++j) {
    EXPECT_EQ(d2[j], SquaredDistance(c.x[idx[j]], c.y[idx[j]], c.z[idx[j]], q.x(), q.y(), q.z()));
    if (j) {
      EXPECT_TRUE(d2[j - 1] < d2[j] || (d2[j - 1] == d2[j] && idx[j - 1] < idx[j]));
    }
  }
  std::vector<uint32_t> appended = {99999u};
  index.RadiusSearch(q, 0.04f, appended, true);
  ASSERT_EQ(appended.size(), idx.size() + 1);
  EXPECT_EQ(appended[0], 99999u);
  EXPECT_TRUE(std::equal(idx.begin(), idx.end(), appended.begin() + 1));
  EXPECT_EQ(index.CountInRadius(q, 0.04f), idx.size());
}

TEST(SpatialIndex, KnnMatchesBruteForce) {
  const Cloud c = SyntheticCloud(8000, 21);
  SpatialIndex index;
  index.Build(c.view(), 0.01f);
  std::vector<uint32_t> got, ref;
  for (int s = 0; s < 100; ++s) {
    const Vec3f q(RandomUniform(1, s, 0) - 0.5f, RandomUniform(1, s, 1) - 0.5f, RandomUniform(1, s, 2) * 0.2f);
    for (int k : {1, 8, 50, 200}) {
      index.Knn(q, k, got);
      KnnBruteForce(c.view(), q, k, ref);
      ASSERT_EQ(got, ref) << "k " << k << " query " << s;
    }
  }
  // Far query and k larger than the cloud.
  index.Knn(Vec3f(100, 100, 100), 3, got);
  KnnBruteForce(c.view(), Vec3f(100, 100, 100), 3, ref);
  EXPECT_EQ(got, ref);
  index.Knn(Vec3f(0, 0, 0), 100000, got);
  EXPECT_EQ(got.size(), index.size());
}

TEST(SpatialIndex, EmptyAndDegenerate) {
  SpatialIndex index;
  Cloud empty;
  index.Build(empty.view(), 0.01f);
  std::vector<uint32_t> out;
  index.RadiusSearch(Vec3f::Zero(), 1.0f, out);
  EXPECT_TRUE(out.empty());
  index.Knn(Vec3f::Zero(), 5, out);
  EXPECT_TRUE(out.empty());
  // All points identical.
  Cloud same(100);
  for (std::size_t i = 0; i < 100; ++i) same.set_point(i, Vec3f(1, 2, 3));
  index.Build(same.view(), 0.01f);
  index.RadiusSearch(Vec3f(1, 2, 3), 0.0f, out);
  EXPECT_EQ(out.size(), 100u);
  EXPECT_THROW(index.Build(same.view(), 0.0f), Error);
  EXPECT_THROW(index.Build(same.view(), std::numeric_limits<float>::quiet_NaN()), Error);
}

TEST(SpatialIndex, HugeExtentEnlargesCell) {
  // Points spread over 1 km with a 1 mm cell would need 1e12 rows: the cell grows, results stay exact.
  Cloud c(2000);
  for (std::size_t i = 0; i < 2000; ++i)
    c.set_point(i, Vec3f(RandomUniform(4, i, 0), RandomUniform(4, i, 1), RandomUniform(4, i, 2)) *
                       (i % 2 ? 1000.0f : 0.1f));
  SpatialIndex index;
  index.Build(c.view(), 0.001f);
  EXPECT_GT(index.cell_m(), 0.001f);
  EXPECT_LE(static_cast<std::size_t>(index.rows()), std::max(SpatialIndex::kMinRowBudget, 4 * c.size()));
  std::vector<uint32_t> got, ref;
  for (std::size_t qi = 0; qi < 50; ++qi) {
    got.clear();
    ref.clear();
    index.RadiusSearch(c.point(qi), 0.02f, got);
    RadiusSearchBruteForce(c.view(), c.point(qi), 0.02f, ref);
    ASSERT_EQ(got, ref);
  }
}

TEST(SpatialIndex, RebuildReusesStorage) {
  const Cloud a = SyntheticCloud(10000, 1), b = SyntheticCloud(9000, 2);
  SpatialIndex index;
  index.Build(a.view(), 0.01f);
  const uint32_t* before = index.sorted_index().data();
  index.Build(b.view(), 0.01f);
  EXPECT_EQ(before, index.sorted_index().data());  // no reallocation below capacity
  std::vector<uint32_t> got, ref;
  index.RadiusSearch(b.point(3), 0.05f, got);
  RadiusSearchBruteForce(b.view(), b.point(3), 0.05f, ref);
  EXPECT_EQ(got, ref);
}

}  // namespace
}  // namespace tongs

// Real clouds: identical index sets to brute force for the radii the pipeline uses (1 cm LRF,
// 3 cm normals, 10 cm image, 11 cm hand neighbourhood) and exact kNN, on every cloud.
#include "geometry/io/cloud_io.h"
namespace tongs {
namespace {
TEST(SpatialIndex, RealCloudsMatchBruteForce) {
  const char* names[] = {"frame_20121214T142255.814212.pcd", "krylon.pcd", "milk.pcd",
                         "milk_cartoon_all_small_clorox.pcd", "table_mug.pcd", "table_scene_mug_stereo_textured.pcd"};
  for (const char* name : names) {
    SCOPED_TRACE(name);
    const Cloud c = ReadCloud(std::string(TONGS_SHARED_DIR) + "/data/clouds/" + name);
    SpatialIndex index;
    index.Build(c.view(), 0.01f);
    ASSERT_EQ(index.size(), c.size());
    std::vector<uint32_t> got, ref, got_sorted;
    std::vector<float> d2;
    for (int s = 0; s < 8; ++s) {
      const std::size_t qi = RandomBelow(static_cast<uint32_t>(c.size()), 17, static_cast<uint64_t>(s));
      // Query at a point, and offset from it (not on a point).
      const Vec3f p = c.point(qi);
      for (const Vec3f& q : {p, Vec3f(p + Vec3f(0.0031f, -0.0017f, 0.0023f))}) {
        for (float r : {0.01f, 0.03f, 0.10f, 0.11f}) {
          got.clear();
          ref.clear();
          index.RadiusSearch(q, r, got);
          RadiusSearchBruteForce(c.view(), q, r, ref);
          ASSERT_EQ(got, ref) << "r " << r << " query " << qi;
          got_sorted.clear();
          d2.clear();
          index.RadiusSearch(q, r, got_sorted, d2, true);
          std::sort(got_sorted.begin(), got_sorted.end());
          ASSERT_EQ(got_sorted, ref);
        }
        for (int k : {1, 51}) {
          index.Knn(q, k, got);
          KnnBruteForce(c.view(), q, k, ref);
          ASSERT_EQ(got, ref) << "k " << k;
        }
      }
    }
  }
}

// SortedRadiusKeys sorts by buckets of d2 (spatial_index.cc): it must give exactly std::sort's
// order of the same keys, also where buckets crowd (a shell of equidistant points), where d2 ties
// (duplicated points: the index decides), for few keys and for r = 0.
std::vector<uint64_t> ReferenceSortedKeys(const SpatialIndex& index, const Vec3f& q, float r) {
  std::vector<uint64_t> keys;
  index.ForEachInRadius(q, r, [&](uint32_t i, float d2) {
    keys.push_back((static_cast<uint64_t>(std::bit_cast<uint32_t>(d2)) << 32) | i);
  });
  std::sort(keys.begin(), keys.end());
  return keys;
}

TEST(SpatialIndex, SortedRadiusKeysIsStdSortOrder) {
  Cloud c(6000);
  const Vec3f centre(0.01f, -0.02f, 0.03f);
  for (std::size_t i = 0; i < c.size(); ++i) {
    const float u = RandomUniform(5, i, 0), v = RandomUniform(5, i, 1);
    const float th = 6.2831853f * u, ph = std::acos(2.0f * v - 1.0f);
    const Vec3f dir(std::sin(ph) * std::cos(th), std::sin(ph) * std::sin(th), std::cos(ph));
    Vec3f p;
    if (i < 2000) {
      p = centre + 0.05f * dir;  // a shell: d2 from `centre` within float rounding of 0.0025
    } else if (i < 2400) {
      p = c.point(i - 400);  // duplicates of the shell's last 400 points: equal d2, index decides
    } else {
      p = centre + Vec3f(u - 0.5f, v - 0.5f, 0.3f * (u - 0.5f)) * 0.3f;  // a tilted plane
    }
    c.set_point(i, p);
  }
  SpatialIndex index;
  index.Build(c.view(), 0.01f);
  std::vector<uint64_t> got;
  std::size_t queries = 0, crowded = 0;
  for (const Vec3f& q : {centre, Vec3f(centre + Vec3f(0.004f, 0.0f, -0.003f)), c.point(2500), c.point(17)}) {
    for (float r : {0.0f, 0.002f, 0.02f, 0.051f, 0.1f, 0.3f}) {
      const std::vector<uint64_t> ref = ReferenceSortedKeys(index, q, r);
      got.assign(3, 12345u);  // stale content: SortedRadiusKeys clears
      index.SortedRadiusKeys(q, r, got);
      ASSERT_EQ(got, ref) << "r " << r << " query " << q.transpose();
      ++queries;
      crowded += (q == centre && r >= 0.051f) ? 1 : 0;
    }
  }
  EXPECT_EQ(queries, 24u);
  EXPECT_EQ(crowded, 3u);
  for (const char* name : {"krylon.pcd", "table_mug.pcd"}) {
    SCOPED_TRACE(name);
    const Cloud real = ReadCloud(std::string(TONGS_SHARED_DIR) + "/data/clouds/" + name);
    index.Build(real.view(), 0.01f);
    for (int s = 0; s < 16; ++s) {
      const Vec3f q = real.point(RandomBelow(static_cast<uint32_t>(real.size()), 23, static_cast<uint64_t>(s)));
      const std::vector<uint64_t> ref = ReferenceSortedKeys(index, q, 0.10f);
      index.SortedRadiusKeys(q, 0.10f, got);
      ASSERT_EQ(got, ref);
    }
  }
}

TEST(SpatialIndex, KnnHintNeverChangesTheResult) {
  const Cloud c = ReadCloud(std::string(TONGS_SHARED_DIR) + "/data/clouds/krylon.pcd");
  SpatialIndex index;
  index.Build(c.view(), 0.005f);
  uint32_t a[20], b[20];
  float da[20], db[20];
  uint64_t h[20];
  for (std::size_t i = 0; i < c.size(); i += 7) {
    for (float hint : {0.0001f, 0.002f, 0.01f, 1.0f}) {
      const std::size_t na = index.Knn(c.point(i), std::span<uint32_t>(a, 20), std::span<float>(da, 20),
                                       std::span<uint64_t>(h, 20), hint);
      const std::size_t nb = index.Knn(c.point(i), std::span<uint32_t>(b, 20), std::span<float>(db, 20),
                                       std::span<uint64_t>(h, 20));
      ASSERT_EQ(na, nb);
      ASSERT_TRUE(std::equal(a, a + na, b));
    }
  }
}
}  // namespace
}  // namespace tongs
