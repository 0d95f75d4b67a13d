// Prints each Info string Coin reads, byte by byte, and each MFString value of each node.
// Build: g++ coinstr.cpp -o coinstr -lCoin (Debian: apt-get install libcoin-dev). Used to check what
// Coin 4.0 reads and writes for tests/coin.rs and tests/data/coin-written*.iv.
#include <Inventor/SoDB.h>
#include <Inventor/SoInteraction.h>
#include <Inventor/SoInput.h>
#include <Inventor/actions/SoSearchAction.h>
#include <Inventor/nodes/SoSeparator.h>
#include <Inventor/nodes/SoInfo.h>
#include <Inventor/nodes/SoText2.h>
#include <Inventor/SoPath.h>
#include <cstdio>
#include <string>
#include <fstream>
#include <sstream>
static void dump(const char* s) { printf("["); for (; *s; ++s) { unsigned char c=*s; if (c>=32 && c<127) putchar(c); else printf("\\x%02x", c);} printf("]\n"); }
int main(int argc, char** argv) {
  SoDB::init(); SoInteraction::init();
  std::ifstream f(argv[1], std::ios::binary);
  std::stringstream ss; ss << f.rdbuf();
  std::string buf = ss.str();
  SoInput in; in.setBuffer(buf.data(), buf.size());
  SoSeparator* root = SoDB::readAll(&in);
  if (!root) { printf("READ FAILED\n"); return 1; }
  root->ref();
  SoSearchAction sa; sa.setType(SoInfo::getClassTypeId()); sa.setInterest(SoSearchAction::ALL); sa.apply(root);
  for (int i = 0; i < sa.getPaths().getLength(); ++i) dump(((SoInfo*)sa.getPaths()[i]->getTail())->string.getValue().getString());
  SoSearchAction sb; sb.setType(SoText2::getClassTypeId()); sb.setInterest(SoSearchAction::ALL); sb.apply(root);
  for (int i = 0; i < sb.getPaths().getLength(); ++i) { SoText2* t=(SoText2*)sb.getPaths()[i]->getTail(); for (int j=0;j<t->string.getNum();++j) dump(t->string[j].getString()); }
  return 0;
}
