// Reads an ASCII Inventor file with Coin and writes it in Coin's binary format to argv[2].
// Build: g++ coinbin.cpp -o coinbin -lCoin (Debian: apt-get install libcoin-dev). Used to check what
// Coin 4.0 reads and writes for tests/coin.rs and tests/data/coin-written*.iv.
#include <Inventor/SoDB.h>
#include <Inventor/SoInteraction.h>
#include <Inventor/SoInput.h>
#include <Inventor/SoOutput.h>
#include <Inventor/actions/SoWriteAction.h>
#include <Inventor/nodes/SoSeparator.h>
#include <cstdio>
int main(int argc, char** argv) {
  SoDB::init(); SoInteraction::init();
  SoInput in; if (!in.openFile(argv[1])) return 2;
  SoSeparator* root = SoDB::readAll(&in);
  if (!root) { printf("READ FAILED\n"); return 1; }
  root->ref();
  SoOutput out; out.setBinary(TRUE); if (!out.openFile(argv[2])) return 3;
  SoWriteAction wa(&out); wa.apply(root); out.closeFile();
  root->unref();
  return 0;
}
