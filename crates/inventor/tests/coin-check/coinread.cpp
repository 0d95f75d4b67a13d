// Reads an Inventor file with Coin's SoDB::readAll and writes what it read to stdout.
// Build: g++ coinread.cpp -o coinread -lCoin (Debian: apt-get install libcoin-dev). Used to check what
// Coin 4.0 reads and writes for tests/coin.rs and tests/data/coin-written*.iv.
#include <Inventor/SoDB.h>
#include <Inventor/SoInteraction.h>
#include <Inventor/SoInput.h>
#include <Inventor/SoOutput.h>
#include <Inventor/actions/SoWriteAction.h>
#include <Inventor/nodes/SoSeparator.h>
#include <cstdio>
#include <string>
#include <fstream>
#include <sstream>
int main(int argc, char** argv) {
  SoDB::init(); SoInteraction::init();
  std::ifstream f(argv[1], std::ios::binary);
  std::stringstream ss; ss << f.rdbuf();
  std::string buf = ss.str();
  SoInput in; in.setBuffer(buf.data(), buf.size());
  SoSeparator* root = SoDB::readAll(&in);
  if (!root) { printf("READ FAILED\n"); return 1; }
  root->ref();
  SoOutput out; SoWriteAction wa(&out); wa.apply(root);
  root->unref();
  return 0;
}
