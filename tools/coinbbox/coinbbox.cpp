// coinbbox FILE...: prints, per file, the world box Coin3D's SoGetBoundingBoxAction gives the
// whole scene (what SoCamera::viewAll frames), as
//   FILE <TAB> xmin ymin zmin <TAB> xmax ymax zmax
// or FILE <TAB> "read failed". Used to make crates/ivray/tests/data/coin-view-boxes.tsv
// (tools/coinbbox/make-table.sh).
#include <Inventor/SbViewportRegion.h>
#include <Inventor/SoDB.h>
#include <Inventor/SoInput.h>
#include <Inventor/actions/SoGetBoundingBoxAction.h>
#include <Inventor/nodes/SoSeparator.h>
#include <cstdio>

int main(int argc, char **argv) {
  SoDB::init();
  for (int i = 1; i < argc; i++) {
    SoInput in;
    SoSeparator *root = in.openFile(argv[i]) ? SoDB::readAll(&in) : nullptr;
    if (!root) {
      printf("%s\tread failed\n", argv[i]);
      continue;
    }
    root->ref();
    SoGetBoundingBoxAction action(SbViewportRegion(256, 256));
    action.apply(root);
    float x0, y0, z0, x1, y1, z1;
    action.getBoundingBox().getBounds(x0, y0, z0, x1, y1, z1);
    printf("%s\t%.9g %.9g %.9g\t%.9g %.9g %.9g\n", argv[i], x0, y0, z0, x1, y1, z1);
    root->unref();
  }
  return 0;
}
