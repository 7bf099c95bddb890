// The shortest complete use of the tongs API: plan grasps on the embedded demo scene.
#include <cstdio>

#include "engine/planner.h"
#include "sim/render.h"

int main() {
  tongs::Planner planner(tongs::PlannerConfig::ForMode(tongs::Mode::kImproved));
  const tongs::Cloud cloud = tongs::DemoCloud(/*seed=*/1);  // or tongs::ReadCloud("scene.pcd")
  const tongs::Result& result = planner.plan({cloud.view(), cloud.viewpoints[0]}, tongs::Deadline::In(2000));
  for (const tongs::Grasp& g : result.grasps) {
    const tongs::Vec3 p = g.T_base_grasp.translation(), a = g.T_base_grasp.linear().col(0);
    std::printf("score %6.2f  palm (%.3f %.3f %.3f)  approach (%.2f %.2f %.2f)  width %.1f mm\n", g.score, p.x(), p.y(),
                p.z(), a.x(), a.y(), a.z(), g.width_m * 1e3);
  }
  return result.grasps.empty() ? 1 : 0;
}
