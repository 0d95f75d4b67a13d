// coinpick: an independent visibility reference for ivray, built on Coin3D's SoRayPickAction.
//
// For every pixel centre of a W x H image it picks the scene through a PerspectiveCamera and
// writes the distance from the eye to the picked point (+inf for a miss) as a PFM, plus a map
// of which kind of shape was hit (PGM). The differential test in
// crates/ivray-cli/tests/coin_diff.rs renders the same cameras with `ivray render` and compares.
//
// Usage: see usage() below, or tools/coin-diff.sh.
//
// What is changed in the scene before picking, and why (see shared/spec/coin-picking.md):
// - Text2, Text3, AsciiText: the two sides' fonts differ, so text is left out of both (ivray
//   renders with --no-text); Coin would pick them.
// - LineSet, IndexedLineSet, PointSet, IndexedPointSet, MarkerSets, NURBS curves: zero-area
//   primitives that ivray skips; Coin hits them only when the ray passes exactly through them.
// - Shapes under DrawStyle LINES, POINTS or INVISIBLE: ivray skips them, Coin picks them as
//   filled faces (SoShape::shouldRayPick looks at the pick style only). Each DrawStyle whose
//   style is not ignored is wrapped as Group { DrawStyle, PickStyle } with UNPICKABLE for a
//   non-FILLED style and SHAPE for FILLED: the pick style element is scoped exactly like the
//   draw style element, so this reproduces "skip shapes under non-filled draw styles".
// - PickStyle nodes of the scene itself are neutralised (they have no rendering effect).
// - Cameras in the scene are removed: the camera given on the command line is placed first.
// - With --no-nurbs, NurbsSurface and IndexedNurbsSurface are removed too.
// - A scene with NURBS surfaces is picked under Complexity { value 1 } (--nurbs-complexity):
//   Coin picks GLU's tessellation, whose density follows the complexity; at the default 0.5
//   the teapot's silhouette and depths are visibly coarse (31 silhouette pixels and depth
//   errors over 2e-2 at 128x128), at 1 it is close to the exact surface. Complexity nodes in
//   the scene still override it, and nothing else Coin picks depends on complexity
//   (Sphere, Cone, Cylinder and Cube are picked analytically).
// - A File node whose include is missing gets the spec's path fallback (section 4.2.6): the
//   trailing components of its name are tried relative to the including file's directory and
//   its ancestors. Coin alone would leave it empty (scenes/chesschairs.iv names an IRIX path).
// Nodes are replaced in place (never removed) so that Switch child indices keep their meaning.
//
// With --sgi, a place where Coin's picking departs from SGI Inventor (and so from the spec
// ivray follows) is undone, so that the remaining differences are ivray's own:
// - IndexedFaceSet: Coin stops generating a face set's polygons at an empty polygon
//   ("-1, -1" in coordIndex; buildings/Barcelona.iv loses its floor and most walls), SGI skips
//   polygons of fewer than 3 vertices and goes on. They are removed from coordIndex.
// (QuadMesh: Coin splits quad (r, c) along the diagonal (r, c)-(r+1, c+1), where SGI's
// triangle strips use (r+1, c)-(r, c+1); ivray follows Coin there, so --sgi leaves QuadMesh
// alone. make_sgi_quadmesh is kept for --sgi-quadmesh, which replays SGI's split.)

#include <Inventor/SbLinear.h>
#include <Inventor/SbViewportRegion.h>
#include <Inventor/SoDB.h>
#include <Inventor/SoInput.h>
#include <Inventor/SoInteraction.h>
#include <Inventor/SoOutput.h>
#include <Inventor/SoPath.h>
#include <Inventor/SoPickedPoint.h>
#include <Inventor/actions/SoGetBoundingBoxAction.h>
#include <Inventor/actions/SoRayPickAction.h>
#include <Inventor/actions/SoSearchAction.h>
#include <Inventor/actions/SoWriteAction.h>
#include <Inventor/errors/SoDebugError.h>
#include <Inventor/errors/SoReadError.h>
#include <Inventor/misc/SoChildList.h>
#include <Inventor/nodekits/SoBaseKit.h>
#include <Inventor/nodes/SoAsciiText.h>
#include <Inventor/nodes/SoCamera.h>
#include <Inventor/nodes/SoComplexity.h>
#include <Inventor/nodes/SoCone.h>
#include <Inventor/nodes/SoCube.h>
#include <Inventor/nodes/SoCylinder.h>
#include <Inventor/nodes/SoDrawStyle.h>
#include <Inventor/nodes/SoFaceSet.h>
#include <Inventor/nodes/SoFile.h>
#include <Inventor/nodes/SoGroup.h>
#include <Inventor/nodes/SoIndexedFaceSet.h>
#include <Inventor/nodes/SoIndexedLineSet.h>
#include <Inventor/nodes/SoIndexedNurbsCurve.h>
#include <Inventor/nodes/SoIndexedNurbsSurface.h>
#include <Inventor/nodes/SoIndexedPointSet.h>
#include <Inventor/nodes/SoIndexedTriangleStripSet.h>
#include <Inventor/nodes/SoInfo.h>
#include <Inventor/nodes/SoLineSet.h>
#include <Inventor/nodes/SoNurbsCurve.h>
#include <Inventor/nodes/SoNurbsSurface.h>
#include <Inventor/nodes/SoPerspectiveCamera.h>
#include <Inventor/nodes/SoPickStyle.h>
#include <Inventor/nodes/SoPointSet.h>
#include <Inventor/nodes/SoQuadMesh.h>
#include <Inventor/nodes/SoSeparator.h>
#include <Inventor/nodes/SoShape.h>
#include <Inventor/nodes/SoSphere.h>
#include <Inventor/nodes/SoText2.h>
#include <Inventor/nodes/SoText3.h>
#include <Inventor/nodes/SoTriangleStripSet.h>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <sys/stat.h>
#include <vector>

namespace {

// Shape classes written to the class map (PGM), one byte per pixel.
enum ShapeClass : unsigned char {
  CLASS_MISS = 0,
  CLASS_SPHERE = 1,
  CLASS_CUBE = 2,
  CLASS_CONE = 3,
  CLASS_CYLINDER = 4,
  CLASS_FACESET = 5,       // IndexedFaceSet, FaceSet
  CLASS_STRIPSET = 6,      // IndexedTriangleStripSet, TriangleStripSet
  CLASS_QUADMESH = 7,
  CLASS_NURBS = 8,         // NurbsSurface, IndexedNurbsSurface (tessellated by GLU)
  CLASS_OTHER = 9,
};

const char *kClassNames[] = {"miss", "sphere", "cube", "cone", "cylinder",
                             "faceset", "stripset", "quadmesh", "nurbs", "other"};

struct View {
  std::string name;
  std::string kind;  // "viewall", "orbit", "look"
  int width = 128, height = 128;
  double azimuth = 0, elevation = 0;  // orbit: degrees
  double distance_scale = 1;          // orbit: multiple of the viewAll distance
  double fov_deg = 45;                // heightAngle in degrees
  bool fov_given = false;
  SbVec3d eye, target, up;            // look
};

struct Options {
  std::string scene;
  std::string out_dir;
  std::string dump_scene;
  std::vector<View> views;
  std::vector<std::pair<int, int>> probes;
  bool no_nurbs = false;
  bool sgi = false;
  bool sgi_quadmesh = false;
  double nurbs_complexity = 1.0;
  bool quiet_coin = true;
};

void usage() {
  std::fprintf(stderr,
      "usage: coinpick SCENE.iv [options]\n"
      "  --out-dir DIR         write DIR/NAME.depth.pfm and DIR/NAME.class.pgm per view\n"
      "  --view SPEC           repeatable; SPEC is one of\n"
      "      NAME:viewall[:WxH]                      the viewer's viewAll (spec 4.13)\n"
      "      NAME:orbit:AZ:EL[:WxH[:DSCALE[:FOV]]]  orbit around the bbox centre at the\n"
      "                                              viewAll distance times DSCALE\n"
      "      NAME:inside:AZ:EL[:WxH[:FOV]]           eye near the bbox centre, looking out\n"
      "                                              along (AZ, EL); FOV default 60\n"
      "      NAME:look:EX,EY,EZ:TX,TY,TZ:UX,UY,UZ:FOV[:WxH]   explicit look-at camera\n"
      "    (AZ, EL, FOV in degrees; default size 128x128, FOV 45)\n"
      "  --probe X,Y           print the pick path of pixel (X, Y) of every view\n"
      "  --no-nurbs            remove NURBS surfaces before picking\n"
      "  --nurbs-complexity V  Complexity value above a scene with NURBS surfaces (default 1:\n"
      "                        finest GLU tessellation; 0 leaves Coin's default of 0.5)\n"
      "  --sgi                 undo a Coin departure from SGI Inventor (see the top of\n"
      "                        coinpick.cpp): IndexedFaceSet stops at an empty face\n"
      "  --sgi-quadmesh        --sgi, and SGI's QuadMesh diagonal (ivray follows Coin's)\n"
      "  --dump-scene FILE     write the scene as picked (after the edits) to FILE\n"
      "  --coin-warnings       show Coin's read warnings\n"
      "Prints one line per view: view NAME size W H eye X Y Z target X Y Z up X Y Z fov DEG\n");
}

bool parse_size(const std::string &s, int &w, int &h) {
  return std::sscanf(s.c_str(), "%dx%d", &w, &h) == 2 && w > 0 && h > 0 && w <= 16384 &&
         h <= 16384;
}

bool parse_vec3(const std::string &s, SbVec3d &v) {
  double x, y, z;
  if (std::sscanf(s.c_str(), "%lf,%lf,%lf", &x, &y, &z) != 3) return false;
  v.setValue(x, y, z);
  return true;
}

std::vector<std::string> split(const std::string &s, char sep) {
  std::vector<std::string> out;
  size_t start = 0;
  for (;;) {
    size_t p = s.find(sep, start);
    out.push_back(s.substr(start, p == std::string::npos ? std::string::npos : p - start));
    if (p == std::string::npos) break;
    start = p + 1;
  }
  return out;
}

bool parse_view(const std::string &spec, View &v) {
  std::vector<std::string> f = split(spec, ':');
  if (f.size() < 2 || f[0].empty()) return false;
  for (char c : f[0])
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.'))
      return false;
  v.name = f[0];
  v.kind = f[1];
  if (v.kind == "viewall") {
    if (f.size() > 3) return false;
    if (f.size() == 3 && !parse_size(f[2], v.width, v.height)) return false;
    return true;
  }
  if (v.kind == "orbit") {
    if (f.size() < 4 || f.size() > 7) return false;
    char *end = nullptr;
    v.azimuth = std::strtod(f[2].c_str(), &end);
    if (*end) return false;
    v.elevation = std::strtod(f[3].c_str(), &end);
    if (*end) return false;
    if (f.size() >= 5 && !f[4].empty() && !parse_size(f[4], v.width, v.height)) return false;
    if (f.size() >= 6) {
      v.distance_scale = std::strtod(f[5].c_str(), &end);
      if (*end || !(v.distance_scale > 0)) return false;
    }
    if (f.size() >= 7) {
      v.fov_deg = std::strtod(f[6].c_str(), &end);
      if (*end || !(v.fov_deg > 0 && v.fov_deg < 180)) return false;
      v.fov_given = true;
    }
    return true;
  }
  if (v.kind == "inside") {
    if (f.size() < 4 || f.size() > 6) return false;
    char *end = nullptr;
    v.azimuth = std::strtod(f[2].c_str(), &end);
    if (*end) return false;
    v.elevation = std::strtod(f[3].c_str(), &end);
    if (*end) return false;
    if (f.size() >= 5 && !f[4].empty() && !parse_size(f[4], v.width, v.height)) return false;
    v.fov_deg = 60;
    if (f.size() >= 6) {
      v.fov_deg = std::strtod(f[5].c_str(), &end);
      if (*end || !(v.fov_deg > 0 && v.fov_deg < 180)) return false;
    }
    v.fov_given = true;
    return true;
  }
  if (v.kind == "look") {
    if (f.size() < 6 || f.size() > 7) return false;
    if (!parse_vec3(f[2], v.eye) || !parse_vec3(f[3], v.target) || !parse_vec3(f[4], v.up))
      return false;
    char *end = nullptr;
    v.fov_deg = std::strtod(f[5].c_str(), &end);
    if (*end || !(v.fov_deg > 0 && v.fov_deg < 180)) return false;
    v.fov_given = true;
    if (f.size() == 7 && !parse_size(f[6], v.width, v.height)) return false;
    return true;
  }
  return false;
}

bool parse_args(int argc, char **argv, Options &o) {
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&](std::string &dst) {
      if (i + 1 >= argc) return false;
      dst = argv[++i];
      return true;
    };
    std::string val;
    if (a == "--out-dir") {
      if (!next(o.out_dir)) return false;
    } else if (a == "--dump-scene") {
      if (!next(o.dump_scene)) return false;
    } else if (a == "--view") {
      View v;
      if (!next(val) || !parse_view(val, v)) {
        std::fprintf(stderr, "coinpick: bad --view '%s'\n", val.c_str());
        return false;
      }
      o.views.push_back(v);
    } else if (a == "--probe") {
      int x, y;
      if (!next(val) || std::sscanf(val.c_str(), "%d,%d", &x, &y) != 2) return false;
      o.probes.emplace_back(x, y);
    } else if (a == "--no-nurbs") {
      o.no_nurbs = true;
    } else if (a == "--sgi") {
      o.sgi = true;
    } else if (a == "--sgi-quadmesh") {
      o.sgi = true;
      o.sgi_quadmesh = true;
    } else if (a == "--nurbs-complexity") {
      char *end = nullptr;
      if (!next(val)) return false;
      o.nurbs_complexity = std::strtod(val.c_str(), &end);
      if (*end || !(o.nurbs_complexity >= 0 && o.nurbs_complexity <= 1)) return false;
    } else if (a == "--coin-warnings") {
      o.quiet_coin = false;
    } else if (a == "-h" || a == "--help") {
      return false;
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "coinpick: unknown option %s\n", a.c_str());
      return false;
    } else if (o.scene.empty()) {
      o.scene = a;
    } else {
      return false;
    }
  }
  if (o.scene.empty()) return false;
  if (o.views.empty()) {
    View v;
    v.name = "viewall";
    v.kind = "viewall";
    o.views.push_back(v);
  }
  return true;
}

// Coin's read warnings (missing includes, unknown fields) go to stderr with a prefix, once each,
// unless --coin-warnings asks for them all.
bool g_quiet = true;
std::set<std::string> g_seen_messages;
void coin_error_handler(const SoError *err, void *) {
  std::string msg = err->getDebugString().getString();
  if (g_quiet) {
    if (g_seen_messages.size() > 50 || !g_seen_messages.insert(msg).second) return;
  }
  std::fprintf(stderr, "coinpick: coin: %s\n", msg.c_str());
}

bool file_exists(const std::string &p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

std::string dir_of(const std::string &p) {
  size_t s = p.rfind('/');
  if (s == std::string::npos) return ".";
  if (s == 0) return "/";
  return p.substr(0, s);
}

// Every node reachable from root (children, File children, kit parts), each with its parents
// and the index it has in each.
struct ParentRef {
  SoNode *parent;
  int index;
};

void collect_paths(SoNode *root, SoType type, SoPathList &out) {
  SoSearchAction sa;
  sa.setType(type, TRUE);
  sa.setInterest(SoSearchAction::ALL);
  sa.setSearchingAll(TRUE);
  sa.apply(root);
  out = sa.getPaths();
}

// Replaces, in every parent that holds it, the node at the tail of each path by `with`.
// Returns the number of replacements.
int replace_everywhere(SoNode *root, SoType type, SoNode *(*make)(SoNode *old)) {
  SoPathList paths;
  collect_paths(root, type, paths);
  std::map<SoNode *, SoNode *> replacement;
  int count = 0;
  for (int i = 0; i < paths.getLength(); ++i) {
    SoFullPath *p = static_cast<SoFullPath *>(paths[i]);
    if (p->getLength() < 2) continue;
    SoNode *node = p->getTail();
    SoNode *parent = p->getNodeFromTail(1);
    if (!parent->isOfType(SoGroup::getClassTypeId())) {
      // SoFile and nodekits keep their children in a private list.
      SoChildList *cl = parent->getChildren();
      if (!cl) continue;
      int idx = p->getIndexFromTail(0);
      if (idx < 0 || idx >= cl->getLength() || (*cl)[idx] != node) continue;
      if (!replacement.count(node)) replacement[node] = make(node);
      cl->set(idx, replacement[node]);
      ++count;
      continue;
    }
    SoGroup *g = static_cast<SoGroup *>(parent);
    int idx = p->getIndexFromTail(0);
    if (idx < 0 || idx >= g->getNumChildren() || g->getChild(idx) != node) {
      idx = g->findChild(node);
      if (idx < 0) continue;  // already replaced through an earlier path
    }
    if (!replacement.count(node)) replacement[node] = make(node);
    g->replaceChild(idx, replacement[node]);
    ++count;
  }
  return count;
}

SoNode *make_placeholder(SoNode *) {
  SoInfo *info = new SoInfo;
  info->string.setValue("removed by coinpick");
  return info;
}

SoNode *make_drawstyle_wrapper(SoNode *old) {
  SoDrawStyle *ds = static_cast<SoDrawStyle *>(old);
  SoGroup *g = new SoGroup;
  g->addChild(ds);
  if (!ds->style.isIgnored()) {
    SoPickStyle *ps = new SoPickStyle;
    ps->style = ds->style.getValue() == SoDrawStyle::FILLED ? SoPickStyle::SHAPE
                                                            : SoPickStyle::UNPICKABLE;
    g->addChild(ps);
  }
  return g;
}

SoNode *make_neutral_pickstyle(SoNode *) {
  SoInfo *info = new SoInfo;
  info->string.setValue("PickStyle neutralised by coinpick");
  return info;
}

// Reads every top-level node of `path` into the File node's child list.
bool load_include(SoFile *file, const std::string &path) {
  SoInput in;
  if (!in.openFile(path.c_str())) return false;
  SoChildList *cl = file->getChildren();
  if (!cl) return false;
  for (;;) {
    SoNode *n = nullptr;
    if (!SoDB::read(&in, n)) return false;
    if (!n) break;
    cl->append(n);
  }
  return true;
}

// The spec's fallback for includes that Coin could not open (4.2.6).
int resolve_missing_includes(SoNode *root, const std::string &scene_path) {
  int resolved = 0;
  for (int round = 0; round < 8; ++round) {  // nested includes appear after loading
    SoFile::setSearchOK(TRUE);
    SoPathList paths;
    collect_paths(root, SoFile::getClassTypeId(), paths);
    bool changed = false;
    std::set<SoNode *> done;
    for (int i = 0; i < paths.getLength(); ++i) {
      SoFullPath *p = static_cast<SoFullPath *>(paths[i]);
      SoFile *f = static_cast<SoFile *>(p->getTail());
      if (done.count(f)) continue;
      done.insert(f);
      SoChildList *cl = f->getChildren();
      if (!cl || cl->getLength() > 0) continue;
      std::string name = f->name.getValue().getString();
      if (name.empty()) continue;
      // The including file: the nearest File above this one, else the scene itself.
      std::string including = scene_path;
      for (int k = p->getLength() - 2; k >= 0; --k) {
        SoNode *n = p->getNode(k);
        if (n->isOfType(SoFile::getClassTypeId())) {
          std::string full = static_cast<SoFile *>(n)->getFullName().getString();
          if (!full.empty()) including = full;
          break;
        }
      }
      std::vector<std::string> comps;
      for (const std::string &c : split(name, '/'))
        if (!c.empty() && c != ".") comps.push_back(c);
      std::string found;
      for (std::string dir = dir_of(including);; dir = dir_of(dir)) {
        for (size_t first = 0; first < comps.size() && found.empty(); ++first) {
          std::string cand = dir;
          for (size_t c = first; c < comps.size(); ++c) cand += "/" + comps[c];
          if (file_exists(cand)) found = cand;
        }
        if (!found.empty() || dir == "/" || dir == "." || dir.empty()) break;
      }
      if (found.empty()) {
        std::fprintf(stderr, "coinpick: include '%s' not found: left empty\n", name.c_str());
        continue;
      }
      if (load_include(f, found)) {
        std::fprintf(stderr, "coinpick: include '%s' resolved as %s\n", name.c_str(),
                     found.c_str());
        ++resolved;
        changed = true;
      }
    }
    if (!changed) break;
  }
  return resolved;
}

// An IndexedFaceSet holding SGI's triangulation of a QuadMesh (spec 4.6): quad (r, c) gives
// (P[r,c], P[r+1,c], P[r,c+1]) and (P[r,c+1], P[r+1,c], P[r+1,c+1]).
SoNode *make_sgi_quadmesh(SoNode *old) {
  SoQuadMesh *qm = static_cast<SoQuadMesh *>(old);
  SoIndexedFaceSet *ifs = new SoIndexedFaceSet;
  ifs->vertexProperty.setValue(qm->vertexProperty.getValue());
  const int rows = qm->verticesPerColumn.getValue();
  const int cols = qm->verticesPerRow.getValue();
  const int start = qm->startIndex.getValue();
  std::vector<int32_t> idx;
  for (int r = 0; r + 1 < rows; ++r) {
    for (int c = 0; c + 1 < cols; ++c) {
      const int32_t a = start + r * cols + c, b = start + (r + 1) * cols + c;
      idx.insert(idx.end(), {a, b, a + 1, -1, a + 1, b, b + 1, -1});
    }
  }
  ifs->coordIndex.setValues(0, int(idx.size()), idx.data());
  ifs->coordIndex.setNum(int(idx.size()));
  return ifs;
}

// Removes polygons of fewer than 3 vertices from every IndexedFaceSet's coordIndex (the
// other index lists do not matter for depth). Returns the number of polygons removed.
int drop_short_polygons(SoNode *root) {
  SoPathList paths;
  collect_paths(root, SoIndexedFaceSet::getClassTypeId(), paths);
  std::set<SoNode *> done;
  int removed = 0;
  for (int i = 0; i < paths.getLength(); ++i) {
    SoNode *n = static_cast<SoFullPath *>(paths[i])->getTail();
    if (!done.insert(n).second) continue;
    SoIndexedFaceSet *ifs = static_cast<SoIndexedFaceSet *>(n);
    const int num = ifs->coordIndex.getNum();
    const int32_t *ci = ifs->coordIndex.getValues(0);
    std::vector<int32_t> out, poly;
    int dropped = 0;
    for (int k = 0; k <= num; ++k) {
      if (k == num || ci[k] < 0) {
        if (poly.size() >= 3) {
          out.insert(out.end(), poly.begin(), poly.end());
          out.push_back(-1);
        } else if (k < num || !poly.empty()) {
          ++dropped;
        }
        poly.clear();
      } else {
        poly.push_back(ci[k]);
      }
    }
    if (dropped) {
      ifs->coordIndex.setNum(int(out.size()));
      ifs->coordIndex.setValues(0, int(out.size()), out.data());
      removed += dropped;
    }
  }
  return removed;
}

ShapeClass classify(const SoNode *n) {
  if (!n) return CLASS_OTHER;
  if (n->isOfType(SoSphere::getClassTypeId())) return CLASS_SPHERE;
  if (n->isOfType(SoCube::getClassTypeId())) return CLASS_CUBE;
  if (n->isOfType(SoCone::getClassTypeId())) return CLASS_CONE;
  if (n->isOfType(SoCylinder::getClassTypeId())) return CLASS_CYLINDER;
  if (n->isOfType(SoIndexedFaceSet::getClassTypeId()) || n->isOfType(SoFaceSet::getClassTypeId()))
    return CLASS_FACESET;
  if (n->isOfType(SoIndexedTriangleStripSet::getClassTypeId()) ||
      n->isOfType(SoTriangleStripSet::getClassTypeId()))
    return CLASS_STRIPSET;
  if (n->isOfType(SoQuadMesh::getClassTypeId())) return CLASS_QUADMESH;
  if (n->isOfType(SoNurbsSurface::getClassTypeId()) ||
      n->isOfType(SoIndexedNurbsSurface::getClassTypeId()))
    return CLASS_NURBS;
  return CLASS_OTHER;
}

struct Camera {
  SbVec3d eye, target, up;
  double fov_deg;
  double near_d, far_d;
};

// The bounding sphere (spec 4.13): centre of the box, radius half its diagonal; an empty box
// gives the unit sphere at the origin.
void bounding_sphere(const SbBox3f &box, SbVec3d &centre, double &radius) {
  if (box.isEmpty()) {
    centre.setValue(0, 0, 0);
    radius = 1;
    return;
  }
  SbVec3f mn = box.getMin(), mx = box.getMax();
  centre.setValue(0.5 * (double(mn[0]) + mx[0]), 0.5 * (double(mn[1]) + mx[1]),
                  0.5 * (double(mn[2]) + mx[2]));
  SbVec3d d(double(mx[0]) - mn[0], double(mx[1]) - mn[1], double(mx[2]) - mn[2]);
  radius = 0.5 * d.length();
  if (!(radius > 0)) radius = 1;  // a single point: any positive size will do
}

// The unit vector from the orbit centre to the eye. Azimuth turns about +Y from +Z towards +X;
// elevation lifts towards +Y: (0, 0) is the default camera's view along -Z.
SbVec3d orbit_offset(double az_deg, double el_deg) {
  const double az = az_deg * M_PI / 180.0, el = el_deg * M_PI / 180.0;
  return SbVec3d(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));
}

Camera camera_for(const View &v, const SbVec3d &centre, double radius) {
  Camera c;
  const double deg = M_PI / 180.0;
  if (v.kind == "look") {
    c.eye = v.eye;
    c.target = v.target;
    c.up = v.up;
    c.fov_deg = v.fov_deg;
  } else if (v.kind == "inside") {
    // Slightly off the centre (a tenth of the radius, sideways), so that symmetric models do
    // not put the eye exactly on a face or an axis.
    SbVec3d dir = orbit_offset(v.azimuth, v.elevation);
    SbVec3d side = orbit_offset(v.azimuth + 90, 0);
    c.eye = centre + side * (0.1 * radius) + SbVec3d(0, 0.05 * radius, 0);
    c.target = c.eye + dir * radius;
    c.up.setValue(0, 1, 0);
    c.fov_deg = v.fov_deg;
  } else {
    // viewAll: d = r / tan(heightAngle / 2), the tangent scaled by the aspect for portrait
    // viewports (spec 4.13, as SGI's SoCamera::viewAll does).
    double ha = (v.fov_given ? v.fov_deg : 45.0) * deg;
    double t = std::tan(ha / 2);
    double aspect = double(v.width) / double(v.height);
    if (aspect < 1) t *= aspect;
    double d = radius / t * v.distance_scale;
    SbVec3d offset = v.kind == "orbit" ? orbit_offset(v.azimuth, v.elevation) : SbVec3d(0, 0, 1);
    c.eye = centre + offset * d;
    c.target = centre;
    c.up.setValue(0, 1, 0);
    c.fov_deg = ha / deg;
  }
  // Near and far enclose the bounding sphere along the view axis, generously: Coin discards
  // hits outside [near, far].
  SbVec3d axis = c.target - c.eye;
  double axis_len = axis.length();
  if (axis_len > 0) axis /= axis_len;
  double zc = (centre - c.eye).dot(axis);
  double far_d = (zc + radius) * 1.5 + radius * 1e-3;
  if (!(far_d > 0)) far_d = radius;  // everything behind the camera: nothing to see
  double near_d = (zc - radius) * 0.5;
  double min_near = far_d * 1e-7;
  if (!(near_d > min_near)) near_d = min_near;
  c.near_d = near_d;
  c.far_d = far_d;
  // Coin stores the camera in single precision: print (and use) exactly those values so that
  // ivray is given the same camera.
  for (int i = 0; i < 3; ++i) {
    c.eye[i] = double(float(c.eye[i]));
    c.target[i] = double(float(c.target[i]));
    c.up[i] = double(float(c.up[i]));
  }
  c.fov_deg = double(float(c.fov_deg));
  return c;
}

bool write_pfm(const std::string &path, int w, int h, const std::vector<float> &rows_top_down) {
  FILE *f = std::fopen(path.c_str(), "wb");
  if (!f) return false;
  std::fprintf(f, "Pf\n%d %d\n-1.0\n", w, h);  // negative scale: little-endian
  bool ok = true;
  for (int y = h - 1; y >= 0 && ok; --y)  // PFM rows go bottom to top
    ok = std::fwrite(&rows_top_down[size_t(y) * w], sizeof(float), size_t(w), f) == size_t(w);
  return std::fclose(f) == 0 && ok;
}

bool write_pgm(const std::string &path, int w, int h, const std::vector<unsigned char> &px) {
  FILE *f = std::fopen(path.c_str(), "wb");
  if (!f) return false;
  std::fprintf(f, "P5\n%d %d\n255\n", w, h);
  bool ok = std::fwrite(px.data(), 1, px.size(), f) == px.size();
  return std::fclose(f) == 0 && ok;
}

void print_path(const SoPath *path) {
  const SoFullPath *p = static_cast<const SoFullPath *>(path);
  for (int i = 0; i < p->getLength(); ++i) {
    SoNode *n = p->getNode(i);
    std::fprintf(stdout, "%s%s", i ? " > " : "    ", n->getTypeId().getName().getString());
    if (n->getName().getLength()) std::fprintf(stdout, "(%s)", n->getName().getString());
    if (i + 1 < p->getLength()) std::fprintf(stdout, "[%d]", p->getIndex(i + 1));
  }
  std::fprintf(stdout, "\n");
}

}  // namespace

int main(int argc, char **argv) {
  Options opt;
  if (!parse_args(argc, argv, opt)) {
    usage();
    return 2;
  }
  g_quiet = opt.quiet_coin;

  // Under Xvfb, Coin explains at length that it disables GL > 1.0 for indirect rendering.
  setenv("COIN_DONT_INFORM_INDIRECT_RENDERING", "1", 0);
  SoDB::init();
  SoInteraction::init();  // node kits (robots/kitMan.iv)
  SoError::setHandlerCallback(coin_error_handler, nullptr);
  SoDebugError::setHandlerCallback(coin_error_handler, nullptr);
  SoReadError::setHandlerCallback(coin_error_handler, nullptr);

  SoInput in;
  if (!in.openFile(opt.scene.c_str())) {
    std::fprintf(stderr, "coinpick: cannot open %s\n", opt.scene.c_str());
    return 1;
  }
  SoSeparator *scene = SoDB::readAll(&in);
  in.closeFile();
  if (!scene) {
    std::fprintf(stderr, "coinpick: cannot read %s\n", opt.scene.c_str());
    return 1;
  }
  scene->ref();

  SoBaseKit::setSearchingChildren(TRUE);
  SoFile::setSearchOK(TRUE);
  resolve_missing_includes(scene, opt.scene);

  // Text first: it must not count in the bounding box either (ivray's --no-text leaves it
  // out the same way).
  int removed = 0;
  removed += replace_everywhere(scene, SoText2::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoText3::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoAsciiText::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoCamera::getClassTypeId(), make_placeholder);

  // The viewer's bounding box, with lines and points still in (SGI's viewAll counts them).
  SbViewportRegion bbox_vp(128, 128);
  SoGetBoundingBoxAction bba(bbox_vp);
  bba.apply(scene);
  SbBox3f box = bba.getBoundingBox();
  SbVec3d centre;
  double radius;
  bounding_sphere(box, centre, radius);

  removed += replace_everywhere(scene, SoLineSet::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoIndexedLineSet::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoPointSet::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoIndexedPointSet::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoNurbsCurve::getClassTypeId(), make_placeholder);
  removed += replace_everywhere(scene, SoIndexedNurbsCurve::getClassTypeId(), make_placeholder);
  if (opt.no_nurbs) {
    removed += replace_everywhere(scene, SoNurbsSurface::getClassTypeId(), make_placeholder);
    removed +=
        replace_everywhere(scene, SoIndexedNurbsSurface::getClassTypeId(), make_placeholder);
  }
  removed += replace_everywhere(scene, SoPickStyle::getClassTypeId(), make_neutral_pickstyle);
  if (opt.sgi) {
    int quadmeshes =
        opt.sgi_quadmesh ? replace_everywhere(scene, SoQuadMesh::getClassTypeId(), make_sgi_quadmesh) : 0;
    int short_polygons = drop_short_polygons(scene);
    std::printf("sgi quadmeshes %d short_polygons %d\n", quadmeshes, short_polygons);
  }
  int wrapped = replace_everywhere(scene, SoDrawStyle::getClassTypeId(), make_drawstyle_wrapper);

  std::printf("scene %s bbox %.9g %.9g %.9g %.9g %.9g %.9g replaced %d drawstyles %d\n",
              opt.scene.c_str(), box.isEmpty() ? 0.0 : box.getMin()[0],
              box.isEmpty() ? 0.0 : box.getMin()[1], box.isEmpty() ? 0.0 : box.getMin()[2],
              box.isEmpty() ? 0.0 : box.getMax()[0], box.isEmpty() ? 0.0 : box.getMax()[1],
              box.isEmpty() ? 0.0 : box.getMax()[2], removed, wrapped);

  SoSeparator *root = new SoSeparator;
  root->ref();
  SoPerspectiveCamera *cam = new SoPerspectiveCamera;
  root->addChild(cam);  // the camera must be traversed before the geometry
  if (opt.nurbs_complexity > 0) {
    SoPathList nurbs, inurbs;
    collect_paths(scene, SoNurbsSurface::getClassTypeId(), nurbs);
    collect_paths(scene, SoIndexedNurbsSurface::getClassTypeId(), inurbs);
    if (nurbs.getLength() + inurbs.getLength() > 0) {
      SoComplexity *cx = new SoComplexity;
      cx->value = float(opt.nurbs_complexity);
      root->addChild(cx);
    }
  }
  root->addChild(scene);

  if (!opt.dump_scene.empty()) {
    SoOutput out;
    if (out.openFile(opt.dump_scene.c_str())) {
      SoWriteAction wa(&out);
      wa.apply(scene);
      out.closeFile();
    }
  }

  int status = 0;
  for (const View &v : opt.views) {
    Camera c = camera_for(v, centre, radius);
    cam->position.setValue(float(c.eye[0]), float(c.eye[1]), float(c.eye[2]));
    cam->orientation.setValue(SbRotation::identity());
    cam->pointAt(SbVec3f(float(c.target[0]), float(c.target[1]), float(c.target[2])),
                 SbVec3f(float(c.up[0]), float(c.up[1]), float(c.up[2])));
    cam->heightAngle = float(c.fov_deg * M_PI / 180.0);
    cam->nearDistance = float(c.near_d);
    cam->farDistance = float(c.far_d);
    cam->viewportMapping = SoCamera::ADJUST_CAMERA;

    std::printf("view %s size %d %d eye %.9g %.9g %.9g target %.9g %.9g %.9g up %.9g %.9g %.9g "
                "fov %.9g near %.9g far %.9g\n",
                v.name.c_str(), v.width, v.height, c.eye[0], c.eye[1], c.eye[2], c.target[0],
                c.target[1], c.target[2], c.up[0], c.up[1], c.up[2], c.fov_deg, c.near_d,
                c.far_d);
    std::fflush(stdout);

    const int w = v.width, h = v.height;
    std::vector<float> depth(size_t(w) * h, std::numeric_limits<float>::infinity());
    std::vector<unsigned char> cls(size_t(w) * h, CLASS_MISS);
    SbViewportRegion vp(static_cast<short>(w), static_cast<short>(h));
    SoRayPickAction pick(vp);
    pick.setPickAll(FALSE);
    pick.setRadius(0);
    // The eye Coin actually uses: the camera position as stored (single precision).
    SbVec3f eyef = cam->position.getValue();
    SbVec3d eye(eyef[0], eyef[1], eyef[2]);
    long hits = 0;
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        pick.setNormalizedPoint(SbVec2f(float((x + 0.5) / w), float(1.0 - (y + 0.5) / h)));
        pick.apply(root);
        const SoPickedPoint *pp = pick.getPickedPoint();
        bool probe = false;
        for (auto &pr : opt.probes) probe |= pr.first == x && pr.second == y;
        if (probe) std::printf("probe %s %d %d:", v.name.c_str(), x, y);
        if (!pp) {
          if (probe) std::printf(" miss\n");
          continue;
        }
        SbVec3f pf = pp->getPoint();
        SbVec3d p(pf[0], pf[1], pf[2]);
        double dist = (p - eye).length();
        depth[size_t(y) * w + x] = float(dist);
        const SoFullPath *path = static_cast<const SoFullPath *>(pp->getPath());
        cls[size_t(y) * w + x] = classify(path ? path->getTail() : nullptr);
        ++hits;
        if (probe) {
          SbVec3f n = pp->getNormal();
          std::printf(" depth %.9g point %.9g %.9g %.9g normal %.6g %.6g %.6g class %s\n", dist,
                      p[0], p[1], p[2], n[0], n[1], n[2],
                      kClassNames[cls[size_t(y) * w + x]]);
          if (path) print_path(path);
        }
      }
    }
    std::printf("picked %s hits %ld of %d\n", v.name.c_str(), hits, w * h);
    if (!opt.out_dir.empty()) {
      std::string base = opt.out_dir + "/" + v.name;
      if (!write_pfm(base + ".depth.pfm", w, h, depth) ||
          !write_pgm(base + ".class.pgm", w, h, cls)) {
        std::fprintf(stderr, "coinpick: cannot write %s.*: %s\n", base.c_str(),
                     std::strerror(errno));
        status = 1;
      }
    }
    std::fflush(stdout);
  }
  root->unref();
  scene->unref();
  return status;
}
