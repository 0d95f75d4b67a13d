// coingl: Coin3D's OpenGL picture of a scene as an Inventor examiner viewer first shows it, as a
// colour reference for ivray (tools/coin-gl-diff.sh compares the two).
//
// The viewer's default view (shared/spec/inventor.md 4.13), rebuilt on Coin's own code:
// - the first camera of the scene (SoSearchAction, which honours Switches) if there is one;
//   else a default PerspectiveCamera on which SoCamera::viewAll(scene, viewport, slack 1) is
//   called, as SoQtViewer::setSceneGraph does;
// - a headlight: a DirectionalLight of intensity 1, white, direction (0.2, -0.2, -0.98) in
//   camera space (SGI's examiner viewer; --headlight changes it), placed above the scene so it
//   lights every shape; the scene's own lights add to it;
// - background black, no antialiasing, the transparency type of a Coin viewer (SoQt's render
//   area draws through SoRenderManager, whose action keeps SoGLRenderAction's default, BLEND
//   since Coin 3.1; SoOffscreenRenderer alone would pick SORTED_OBJECT_BLEND; --transparency
//   picks another), rendered by SoGLRenderAction into a GLX pbuffer of
//   the image's size. (SoOffscreenRenderer would do the same, but Coin 4.0 asks GLX for a
//   pixmap context, which Mesa's software GL under Xvfb gives without a usable GL: empty
//   glGetString, no picture. A pbuffer context is direct and draws with llvmpipe.)
//
// Every picture is rendered twice, over a black and over a white background: a pixel is
// covered where the two differ from their backgrounds (a dark shape on black still counts,
// a half-transparent one too). The comparison derives the silhouette from the pair.
//
// With --clamp-diffuse, diffuse colours above 1 are clamped before drawing: Coin wraps them
// around where SGI's Inventor clamped them (see clamp_diffuse_colours).
//
// With --bare, a second pair is rendered with text, lines/points and textures taken out
// (same camera, computed with them in): what a renderer that lacks those draws. The
// comparison uses it to say whether missing features explain a difference.
//
// Under Xvfb and Mesa (software GL): see tools/coin-gl-diff.sh.

#include <Inventor/SbLinear.h>
#include <Inventor/SbViewportRegion.h>
#include <Inventor/SoDB.h>
#include <Inventor/SoInput.h>
#include <Inventor/SoInteraction.h>
#include <Inventor/SoPath.h>
#include <Inventor/actions/SoGLRenderAction.h>
#include <Inventor/actions/SoGetBoundingBoxAction.h>
#include <Inventor/actions/SoSearchAction.h>
#include <Inventor/elements/SoGLCacheContextElement.h>
#include <Inventor/errors/SoDebugError.h>
#include <Inventor/errors/SoReadError.h>
#include <Inventor/misc/SoChildList.h>
#include <Inventor/nodekits/SoBaseKit.h>
#include <Inventor/nodes/SoAsciiText.h>
#include <Inventor/nodes/SoBaseColor.h>
#include <Inventor/nodes/SoCamera.h>
#include <Inventor/nodes/SoDirectionalLight.h>
#include <Inventor/nodes/SoDrawStyle.h>
#include <Inventor/nodes/SoFile.h>
#include <Inventor/nodes/SoGroup.h>
#include <Inventor/nodes/SoIndexedLineSet.h>
#include <Inventor/nodes/SoIndexedNurbsCurve.h>
#include <Inventor/nodes/SoIndexedPointSet.h>
#include <Inventor/nodes/SoInfo.h>
#include <Inventor/nodes/SoLineSet.h>
#include <Inventor/nodes/SoMaterial.h>
#include <Inventor/nodes/SoNurbsCurve.h>
#include <Inventor/nodes/SoPerspectiveCamera.h>
#include <Inventor/nodes/SoPointSet.h>
#include <Inventor/nodes/SoSeparator.h>
#include <Inventor/nodes/SoText2.h>
#include <Inventor/nodes/SoText3.h>
#include <Inventor/nodes/SoTexture2.h>

#include <GL/gl.h>
#include <GL/glx.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <sys/stat.h>
#include <vector>

namespace {

struct Options {
  std::string scene;
  std::string out_dir = ".";
  std::string name = "coin";
  int width = 256, height = 256;
  bool headlight = true;
  SbVec3f headlight_dir = SbVec3f(0.2f, -0.2f, -0.9797959f);
  std::string transparency;  // empty: Coin's default
  bool bare = false;
  bool clamp_diffuse = false;
};

void usage() {
  std::fprintf(stderr,
      "usage: coingl SCENE.iv [options]\n"
      "  --out-dir DIR          where the images go (default .)\n"
      "  --name NAME            images are DIR/NAME.black.ppm, DIR/NAME.white.ppm (default coin)\n"
      "  --size WxH             image size (default 256x256)\n"
      "  --headlight X,Y,Z      headlight direction in camera space (default 0.2,-0.2,-0.98)\n"
      "  --no-headlight         no headlight\n"
      "  --transparency T       screen-door, blend, delayed-blend, sorted-object-blend, ...\n"
      "                         (default: Coin's default, BLEND)\n"
      "  --clamp-diffuse        clamp Material and BaseColor diffuse colours to [0, 1] first\n"
      "                         (Coin packs them into 8 bits modulo 256: 1.7 draws as 0.69)\n"
      "  --bare                 also DIR/NAME.bare.{black,white}.ppm: text, lines, points and\n"
      "                         textures removed, same camera\n"
      "Prints the scene's bounding box, the camera (position, orientation, heightAngle,\n"
      "near, far, focalDistance and the equivalent look-at), and node counts.\n");
}

bool parse_vec3(const char *s, SbVec3f &v) {
  float x, y, z;
  if (std::sscanf(s, "%f,%f,%f", &x, &y, &z) != 3) return false;
  v.setValue(x, y, z);
  return true;
}

bool parse_transparency(const std::string &s, SoGLRenderAction::TransparencyType &t) {
  static const std::map<std::string, SoGLRenderAction::TransparencyType> names = {
      {"screen-door", SoGLRenderAction::SCREEN_DOOR},
      {"add", SoGLRenderAction::ADD},
      {"delayed-add", SoGLRenderAction::DELAYED_ADD},
      {"sorted-object-add", SoGLRenderAction::SORTED_OBJECT_ADD},
      {"blend", SoGLRenderAction::BLEND},
      {"delayed-blend", SoGLRenderAction::DELAYED_BLEND},
      {"sorted-object-blend", SoGLRenderAction::SORTED_OBJECT_BLEND},
      {"sorted-triangle-blend", SoGLRenderAction::SORTED_OBJECT_SORTED_TRIANGLE_BLEND},
      {"none", SoGLRenderAction::NONE},
  };
  auto it = names.find(s);
  if (it == names.end()) return false;
  t = it->second;
  return true;
}

bool parse_args(int argc, char **argv, Options &o) {
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    const char *val = i + 1 < argc ? argv[i + 1] : nullptr;
    if (a == "--out-dir" && val) {
      o.out_dir = val;
      ++i;
    } else if (a == "--name" && val) {
      o.name = val;
      ++i;
    } else if (a == "--size" && val) {
      if (std::sscanf(val, "%dx%d", &o.width, &o.height) != 2 || o.width <= 0 ||
          o.height <= 0 || o.width > 8192 || o.height > 8192)
        return false;
      ++i;
    } else if (a == "--headlight" && val) {
      if (!parse_vec3(val, o.headlight_dir) || o.headlight_dir.length() == 0) return false;
      o.headlight_dir.normalize();
      ++i;
    } else if (a == "--no-headlight") {
      o.headlight = false;
    } else if (a == "--transparency" && val) {
      SoGLRenderAction::TransparencyType t;
      if (!parse_transparency(val, t)) return false;
      o.transparency = val;
      ++i;
    } else if (a == "--clamp-diffuse") {
      o.clamp_diffuse = true;
    } else if (a == "--bare") {
      o.bare = true;
    } else if (!a.empty() && a[0] == '-') {
      return false;
    } else if (o.scene.empty()) {
      o.scene = a;
    } else {
      return false;
    }
  }
  return !o.scene.empty();
}

// Coin's read warnings, each once, so that a log stays readable.
std::set<std::string> g_seen;
void coin_message(const SoError *err, void *) {
  std::string msg = err->getDebugString().getString();
  if (g_seen.size() > 40 || !g_seen.insert(msg).second) return;
  std::fprintf(stderr, "coingl: coin: %s\n", msg.c_str());
}

bool is_file(const std::string &p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

std::string parent_dir(const std::string &p) {
  size_t s = p.rfind('/');
  if (s == std::string::npos) return ".";
  return s == 0 ? "/" : p.substr(0, s);
}

SoPathList find_all(SoNode *root, SoType type, bool through_switches) {
  SoSearchAction sa;
  sa.setType(type, TRUE);
  sa.setInterest(SoSearchAction::ALL);
  sa.setSearchingAll(through_switches ? TRUE : FALSE);
  sa.apply(root);
  return sa.getPaths();
}

// A File node that Coin could not open keeps no children. The spec's fallback (4.2.6, which
// ivray and coinpick follow): drop leading components of its name until the rest exists
// relative to the including file's folder or one of its ancestors. scenes/chesschairs.iv
// names its board by an IRIX path.
void resolve_includes(SoNode *root, const std::string &scene) {
  for (int round = 0; round < 8; ++round) {  // an include may hold includes of its own
    bool loaded = false;
    SoPathList paths = find_all(root, SoFile::getClassTypeId(), true);
    std::set<SoNode *> seen;
    for (int i = 0; i < paths.getLength(); ++i) {
      SoFullPath *p = static_cast<SoFullPath *>(paths[i]);
      SoFile *file = static_cast<SoFile *>(p->getTail());
      if (!seen.insert(file).second) continue;
      SoChildList *kids = file->getChildren();
      std::string name = file->name.getValue().getString();
      if (!kids || kids->getLength() > 0 || name.empty()) continue;
      std::string including = scene;
      for (int k = p->getLength() - 2; k >= 0; --k) {
        if (p->getNode(k)->isOfType(SoFile::getClassTypeId())) {
          std::string full = static_cast<SoFile *>(p->getNode(k))->getFullName().getString();
          if (!full.empty()) including = full;
          break;
        }
      }
      std::vector<std::string> parts;
      size_t start = 0;
      while (start <= name.size()) {
        size_t slash = name.find('/', start);
        std::string part = name.substr(start, slash == std::string::npos ? std::string::npos
                                                                          : slash - start);
        if (!part.empty() && part != ".") parts.push_back(part);
        if (slash == std::string::npos) break;
        start = slash + 1;
      }
      std::string found;
      for (std::string dir = parent_dir(including); found.empty();) {
        for (size_t first = 0; first < parts.size() && found.empty(); ++first) {
          std::string candidate = dir;
          for (size_t c = first; c < parts.size(); ++c) candidate += "/" + parts[c];
          if (is_file(candidate)) found = candidate;
        }
        if (dir == "/" || dir == ".") break;
        dir = parent_dir(dir);
      }
      if (found.empty()) {
        std::fprintf(stderr, "coingl: include '%s' not found\n", name.c_str());
        continue;
      }
      SoInput in;
      if (!in.openFile(found.c_str())) continue;
      SoNode *n = nullptr;
      while (SoDB::read(&in, n) && n) kids->append(n);
      std::fprintf(stderr, "coingl: include '%s' read from %s\n", name.c_str(), found.c_str());
      loaded = true;
    }
    if (!loaded) return;
  }
}

// Replaces every node of `type` (all of them, active or not) by an Info node, in place so that
// Switch indices keep their meaning. Returns how many places were changed.
int replace_all(SoNode *root, SoType type, SoNode *(*make)(SoNode *)) {
  SoPathList paths = find_all(root, type, true);
  std::map<SoNode *, SoNode *> with;
  int changed = 0;
  for (int i = 0; i < paths.getLength(); ++i) {
    SoFullPath *p = static_cast<SoFullPath *>(paths[i]);
    if (p->getLength() < 2) continue;
    SoNode *node = p->getTail();
    SoNode *parent = p->getNodeFromTail(1);
    SoChildList *kids = parent->getChildren();
    if (!kids) continue;
    int idx = p->getIndexFromTail(0);
    if (idx < 0 || idx >= kids->getLength() || (*kids)[idx] != node) {
      idx = kids->find(node);
      if (idx < 0) continue;  // replaced already through another path
    }
    if (!with.count(node)) with[node] = make(node);
    if (parent->isOfType(SoGroup::getClassTypeId()))
      static_cast<SoGroup *>(parent)->replaceChild(idx, with[node]);
    else
      kids->set(idx, with[node]);
    ++changed;
  }
  return changed;
}

// Coin sends a diffuse colour to GL packed into 8 bits per channel without clamping it first,
// so a component above 1 wraps around (toys/legoDog's 1.7 draws as 0.69, furniture/table's
// 1.5 1.3 1.1 as 0.49 0.29 0.09); GL's glColor, through which SGI's Inventor sent it, clamps
// to [0, 1]. This undoes the wrap by clamping every diffuse colour in the scene beforehand.
// Returns the number of values changed.
int clamp_diffuse_colours(SoNode *root) {
  int changed = 0;
  auto clamp_field = [&changed](SoMFColor &field) {
    for (int i = 0; i < field.getNum(); ++i) {
      SbColor c = field[i];
      SbColor d(std::min(std::max(c[0], 0.0f), 1.0f), std::min(std::max(c[1], 0.0f), 1.0f),
                std::min(std::max(c[2], 0.0f), 1.0f));
      if (d != c) {
        field.set1Value(i, d);
        ++changed;
      }
    }
  };
  std::set<SoNode *> seen;
  SoPathList materials = find_all(root, SoMaterial::getClassTypeId(), true);
  for (int i = 0; i < materials.getLength(); ++i) {
    SoNode *n = static_cast<SoFullPath *>(materials[i])->getTail();
    if (seen.insert(n).second) clamp_field(static_cast<SoMaterial *>(n)->diffuseColor);
  }
  SoPathList bases = find_all(root, SoBaseColor::getClassTypeId(), true);
  for (int i = 0; i < bases.getLength(); ++i) {
    SoNode *n = static_cast<SoFullPath *>(bases[i])->getTail();
    if (seen.insert(n).second) clamp_field(static_cast<SoBaseColor *>(n)->rgb);
  }
  return changed;
}

SoNode *make_info(SoNode *) {
  SoInfo *info = new SoInfo;
  info->string.setValue("removed by coingl --bare");
  return info;
}

// A DrawStyle LINES or POINTS becomes INVISIBLE: the shapes under it are the wireframe a bare
// renderer does not draw. FILLED and INVISIBLE stay as they are.
SoNode *make_filled_only(SoNode *old) {
  SoDrawStyle *ds = static_cast<SoDrawStyle *>(old);
  SoDrawStyle *copy = static_cast<SoDrawStyle *>(ds->copy());
  const int style = ds->style.getValue();
  if (!ds->style.isIgnored() && (style == SoDrawStyle::LINES || style == SoDrawStyle::POINTS))
    copy->style = SoDrawStyle::INVISIBLE;
  return copy;
}

int count_of(SoNode *root, SoType type) {
  return find_all(root, type, false).getLength();  // active ones only
}

// A direct GLX context on a pbuffer of w x h with 8-bit RGB, a depth buffer and no
// multisampling (the viewer's picture is not antialiased).
struct GLTarget {
  Display *display = nullptr;
  GLXPbuffer pbuffer = 0;
  GLXContext context = nullptr;
};

bool make_gl_target(int w, int h, GLTarget &t) {
  t.display = XOpenDisplay(nullptr);
  if (!t.display) {
    std::fprintf(stderr, "coingl: cannot open the X display (run under xvfb-run)\n");
    return false;
  }
  const int want[] = {GLX_DRAWABLE_TYPE, GLX_PBUFFER_BIT, GLX_RENDER_TYPE, GLX_RGBA_BIT,
                      GLX_RED_SIZE, 8, GLX_GREEN_SIZE, 8, GLX_BLUE_SIZE, 8, GLX_DEPTH_SIZE, 24,
                      None};
  int n = 0;
  GLXFBConfig *configs = glXChooseFBConfig(t.display, DefaultScreen(t.display), want, &n);
  GLXFBConfig chosen = nullptr;
  for (int i = 0; i < n && !chosen; ++i) {
    int r = 0, g = 0, b = 0, samples = 0;
    glXGetFBConfigAttrib(t.display, configs[i], GLX_RED_SIZE, &r);
    glXGetFBConfigAttrib(t.display, configs[i], GLX_GREEN_SIZE, &g);
    glXGetFBConfigAttrib(t.display, configs[i], GLX_BLUE_SIZE, &b);
    glXGetFBConfigAttrib(t.display, configs[i], GLX_SAMPLE_BUFFERS, &samples);
    if (r == 8 && g == 8 && b == 8 && samples == 0) chosen = configs[i];
  }
  if (!chosen) {
    std::fprintf(stderr, "coingl: no 8-bit RGB pbuffer configuration (%d offered)\n", n);
    return false;
  }
  const int size[] = {GLX_PBUFFER_WIDTH, w, GLX_PBUFFER_HEIGHT, h, None};
  t.pbuffer = glXCreatePbuffer(t.display, chosen, size);
  t.context = glXCreateNewContext(t.display, chosen, GLX_RGBA_TYPE, nullptr, True);
  XFree(configs);
  if (!t.pbuffer || !t.context ||
      !glXMakeContextCurrent(t.display, t.pbuffer, t.pbuffer, t.context)) {
    std::fprintf(stderr, "coingl: cannot make a GLX pbuffer context current\n");
    return false;
  }
  const GLubyte *renderer = glGetString(GL_RENDERER);
  std::printf("gl %s%s\n", renderer ? reinterpret_cast<const char *>(renderer) : "?",
              glXIsDirect(t.display, t.context) ? "" : " (indirect)");
  return true;
}

// Writes w x h RGB pixels read by glReadPixels (rows bottom to top) as a binary PPM with rows
// top to bottom.
bool write_ppm(const std::string &path, const unsigned char *buf, int w, int h) {
  FILE *f = std::fopen(path.c_str(), "wb");
  if (!f) return false;
  std::fprintf(f, "P6\n%d %d\n255\n", w, h);
  bool ok = true;
  for (int y = h - 1; y >= 0 && ok; --y)
    ok = std::fwrite(buf + size_t(y) * w * 3, 1, size_t(w) * 3, f) == size_t(w) * 3;
  return std::fclose(f) == 0 && ok;
}

// Renders the scene over a black and over a white background, each to STEM.black.ppm and
// STEM.white.ppm.
bool render_pair(SoGLRenderAction &action, SoNode *root, const Options &o,
                 const std::string &stem) {
  const float backgrounds[2] = {0.0f, 1.0f};
  const char *suffix[2] = {".black.ppm", ".white.ppm"};
  std::vector<unsigned char> pixels(size_t(o.width) * o.height * 3);
  for (int k = 0; k < 2; ++k) {
    glViewport(0, 0, o.width, o.height);
    glClearColor(backgrounds[k], backgrounds[k], backgrounds[k], 0.0f);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glEnable(GL_DEPTH_TEST);
    action.apply(root);
    glFinish();
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    GLint drawn = GL_BACK;  // a double-buffered pbuffer draws to the back buffer
    glGetIntegerv(GL_DRAW_BUFFER, &drawn);
    glReadBuffer(GLenum(drawn));
    glReadPixels(0, 0, o.width, o.height, GL_RGB, GL_UNSIGNED_BYTE, pixels.data());
    if (glGetError() != GL_NO_ERROR) {
      std::fprintf(stderr, "coingl: reading the picture back failed\n");
      return false;
    }
    std::string path = o.out_dir + "/" + stem + suffix[k];
    if (!write_ppm(path, pixels.data(), o.width, o.height)) {
      std::fprintf(stderr, "coingl: cannot write %s: %s\n", path.c_str(), std::strerror(errno));
      return false;
    }
  }
  return true;
}

const char *transparency_name(SoGLRenderAction::TransparencyType t) {
  switch (t) {
    case SoGLRenderAction::SCREEN_DOOR: return "screen-door";
    case SoGLRenderAction::ADD: return "add";
    case SoGLRenderAction::DELAYED_ADD: return "delayed-add";
    case SoGLRenderAction::SORTED_OBJECT_ADD: return "sorted-object-add";
    case SoGLRenderAction::BLEND: return "blend";
    case SoGLRenderAction::DELAYED_BLEND: return "delayed-blend";
    case SoGLRenderAction::SORTED_OBJECT_BLEND: return "sorted-object-blend";
    case SoGLRenderAction::SORTED_OBJECT_SORTED_TRIANGLE_BLEND: return "sorted-triangle-blend";
    case SoGLRenderAction::NONE: return "none";
    default: return "other";
  }
}

}  // namespace

int main(int argc, char **argv) {
  Options o;
  if (!parse_args(argc, argv, o)) {
    usage();
    return 2;
  }
  // Under Xvfb Coin otherwise explains at length that indirect rendering limits GL to 1.0.
  setenv("COIN_DONT_INFORM_INDIRECT_RENDERING", "1", 0);
  SoDB::init();
  SoInteraction::init();  // node kits (robots/kitMan.iv)
  SoError::setHandlerCallback(coin_message, nullptr);
  SoDebugError::setHandlerCallback(coin_message, nullptr);
  SoReadError::setHandlerCallback(coin_message, nullptr);

  SoInput in;
  if (!in.openFile(o.scene.c_str())) {
    std::fprintf(stderr, "coingl: cannot open %s\n", o.scene.c_str());
    return 1;
  }
  SoSeparator *scene = SoDB::readAll(&in);
  in.closeFile();
  if (!scene) {
    std::fprintf(stderr, "coingl: cannot read %s\n", o.scene.c_str());
    return 1;
  }
  scene->ref();
  SoBaseKit::setSearchingChildren(TRUE);
  resolve_includes(scene, o.scene);
  if (o.clamp_diffuse) std::printf("clamped %d\n", clamp_diffuse_colours(scene));

  const SbViewportRegion vp(short(o.width), short(o.height));
  SoGetBoundingBoxAction bba(vp);
  bba.apply(scene);
  const SbBox3f box = bba.getBoundingBox();

  // The viewer's camera: the scene's first (active) camera, else viewAll on a new one.
  SoSeparator *root = new SoSeparator;
  root->ref();
  SoCamera *camera = nullptr;
  const char *source = "scene";
  {
    SoPathList cams = find_all(scene, SoCamera::getClassTypeId(), false);
    if (cams.getLength() > 0) camera = static_cast<SoCamera *>(cams[0]->getTail());
  }
  if (!camera) {
    source = "viewall";
    camera = new SoPerspectiveCamera;
    camera->viewAll(scene, vp, 1.0f);
    root->addChild(camera);
  }
  GLTarget gl;
  if (!make_gl_target(o.width, o.height, gl)) return 1;
  SoGLRenderAction action(vp);
  action.setCacheContext(SoGLCacheContextElement::getUniqueCacheContext());
  SoGLRenderAction::TransparencyType transparency = action.getTransparencyType();
  if (!o.transparency.empty()) parse_transparency(o.transparency, transparency);
  action.setTransparencyType(transparency);

  // The headlight's world direction: the camera orientation applied to its camera-space
  // direction (the viewer keeps a Rotation equal to the orientation above it).
  SbVec3f light_dir;
  camera->orientation.getValue().multVec(o.headlight_dir, light_dir);
  if (o.headlight) {
    SoDirectionalLight *head = new SoDirectionalLight;
    head->direction = light_dir;
    head->intensity = 1.0f;
    head->color = SbColor(1, 1, 1);
    root->addChild(head);
  }
  root->addChild(scene);

  // The camera as ivray needs it: eye, the point focalDistance ahead, up, vertical angle.
  const SbRotation rot = camera->orientation.getValue();
  SbVec3f ahead, up, axis;
  float angle;
  rot.multVec(SbVec3f(0, 0, -1), ahead);
  rot.multVec(SbVec3f(0, 1, 0), up);
  rot.getValue(axis, angle);
  const SbVec3f eye = camera->position.getValue();
  const float focal = camera->focalDistance.getValue();
  const SbVec3f target = eye + ahead * focal;
  float height_angle = 0;
  if (camera->isOfType(SoPerspectiveCamera::getClassTypeId()))
    height_angle = static_cast<SoPerspectiveCamera *>(camera)->heightAngle.getValue();

  if (box.isEmpty()) {
    std::printf("bbox empty\n");
  } else {
    std::printf("bbox %.9g %.9g %.9g %.9g %.9g %.9g\n", box.getMin()[0], box.getMin()[1],
                box.getMin()[2], box.getMax()[0], box.getMax()[1], box.getMax()[2]);
  }
  std::printf("camera %s %s position %.9g %.9g %.9g orientation %.9g %.9g %.9g %.9g "
              "heightAngle %.9g near %.9g far %.9g focalDistance %.9g\n",
              source, camera->getTypeId().getName().getString(), eye[0], eye[1], eye[2],
              axis[0], axis[1], axis[2], angle, height_angle,
              camera->nearDistance.getValue(), camera->farDistance.getValue(), focal);
  std::printf("view size %d %d eye %.9g %.9g %.9g target %.9g %.9g %.9g up %.9g %.9g %.9g "
              "fov %.9g\n",
              o.width, o.height, eye[0], eye[1], eye[2], target[0], target[1], target[2], up[0],
              up[1], up[2], double(height_angle) * 180.0 / M_PI);
  std::printf("headlight %s world %.9g %.9g %.9g transparency %s\n", o.headlight ? "on" : "off",
              light_dir[0], light_dir[1], light_dir[2], transparency_name(transparency));
  std::printf("nodes text %d lines %d textures %d drawstyles %d\n",
              count_of(scene, SoText2::getClassTypeId()) +
                  count_of(scene, SoText3::getClassTypeId()) +
                  count_of(scene, SoAsciiText::getClassTypeId()),
              count_of(scene, SoLineSet::getClassTypeId()) +
                  count_of(scene, SoIndexedLineSet::getClassTypeId()) +
                  count_of(scene, SoPointSet::getClassTypeId()) +
                  count_of(scene, SoIndexedPointSet::getClassTypeId()) +
                  count_of(scene, SoNurbsCurve::getClassTypeId()) +
                  count_of(scene, SoIndexedNurbsCurve::getClassTypeId()),
              count_of(scene, SoTexture2::getClassTypeId()),
              count_of(scene, SoDrawStyle::getClassTypeId()));
  std::fflush(stdout);

  int status = render_pair(action, root, o, o.name) ? 0 : 1;

  if (status == 0 && o.bare) {
    int removed = 0;
    const SoType strip[] = {SoText2::getClassTypeId(),         SoText3::getClassTypeId(),
                            SoAsciiText::getClassTypeId(),     SoLineSet::getClassTypeId(),
                            SoIndexedLineSet::getClassTypeId(), SoPointSet::getClassTypeId(),
                            SoIndexedPointSet::getClassTypeId(), SoNurbsCurve::getClassTypeId(),
                            SoIndexedNurbsCurve::getClassTypeId(), SoTexture2::getClassTypeId()};
    for (const SoType &t : strip) removed += replace_all(scene, t, make_info);
    removed += replace_all(scene, SoDrawStyle::getClassTypeId(), make_filled_only);
    std::printf("bare replaced %d\n", removed);
    std::fflush(stdout);
    status = render_pair(action, root, o, o.name + ".bare") ? 0 : 1;
  }
  root->unref();
  scene->unref();
  return status;
}
