#include <catch2/catch.hpp>

#include <fstream>
#include <string>

#include "pipeline/sha256.h"
#include "support/test_support.h"

TEST_CASE("SHA-256 matches the FIPS 180-4 test vectors", "[hash]") {
  REQUIRE(psm::sha256_hex("") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  REQUIRE(psm::sha256_hex("abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  REQUIRE(psm::sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq") ==
          "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  psm::Sha256 h;
  const std::string chunk(1000, 'a');
  for (int i = 0; i < 1000; ++i) h.update(chunk);
  REQUIRE(h.hex_digest() == "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST_CASE("file and folder hashes", "[hash]") {
  const auto dir = psm::test::fresh_dir("hash");
  std::ofstream(dir / "a.txt") << "abc";
  REQUIRE(psm::sha256_file(dir / "a.txt") == psm::sha256_hex("abc"));
  const std::string before = psm::sha256_tree(dir);
  std::ofstream(dir / "b.txt") << "x";
  REQUIRE(psm::sha256_tree(dir) != before);
}
