// A downstream user of the installed tongs package.
#include <cstdio>

#include "engine/selection.h"
#include "geometry/cloud.h"

int main() {
  tongs::Cloud cloud(3);
  cloud.set_point(1, {0.1f, 0.2f, 0.3f});
  tongs::SelectionConfig cfg;
  cfg.Validate("selection.");
  std::printf("downstream ok: %zu points, alpha %.1f\n", cloud.size(), cfg.alpha);
  return cloud.size() == 3 ? 0 : 1;
}
