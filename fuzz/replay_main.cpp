// Runs a fuzz target once on each file given (or on each file in the folders given): the seeds and the
// regression inputs in tests/data/fuzz/ replay in ctest with any compiler, while scripts/fuzz.sh links
// the same targets with libFuzzer (clang) to search.
//   fuzz_TARGET [--mutate N] FILE|FOLDER...
// --mutate N also runs N mutants of each input: a short, seeded search with no libFuzzer (bit flips, bytes that
// parsers care about, numbers swapped for extreme ones, cuts, repeats, splices). The same N gives the same
// mutants on every machine, so a finding fails the same way each time. Before each run the input is written to
// TARGET.last_input in the working folder: after a crash, that file is the reproducer.
#include <algorithm>
#include <array>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

std::string g_last_input_path;

void runOne(const std::string& bytes) {
  if (!g_last_input_path.empty()) {
    if (FILE* f = std::fopen(g_last_input_path.c_str(), "wb")) {
      std::fwrite(bytes.data(), 1, bytes.size(), f);
      std::fclose(f);
    }
  }
  LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
}

// One random edit of `s`; `other` is another input to splice from.
std::string mutate(std::string s, const std::string& other, std::mt19937_64& rng) {
  static const std::array<const char*, 16> kNumbers = {"0", "-1", "1e308", "-1e308", "nan", "inf", "2147483648",
                                                      "-2147483649", "4294967296", "1e-320", "0.0", "65537",
                                                      "99999999999999999999", "0x10", "1e5", "-0"};
  static const std::string kBytes = std::string("\0\n\r\t \"'{}[],:#-=.0123456789eE\xff", 30);
  auto pick = [&](size_t n) { return n == 0 ? size_t{0} : static_cast<size_t>(rng() % n); };
  const int edits = 1 + static_cast<int>(pick(4));
  for (int e = 0; e < edits; ++e) {
    switch (pick(8)) {
      case 0:  // flip a bit
        if (!s.empty()) s[pick(s.size())] ^= static_cast<char>(1u << pick(8));
        break;
      case 1:  // a byte parsers care about
        if (!s.empty()) s[pick(s.size())] = kBytes[pick(kBytes.size())];
        break;
      case 2: {  // a number swapped for an extreme one
        std::vector<size_t> starts;
        for (size_t i = 0; i < s.size(); ++i)
          if (std::isdigit(static_cast<unsigned char>(s[i])) && (i == 0 || !std::isalnum(static_cast<unsigned char>(s[i - 1]))))
            starts.push_back(i);
        if (starts.empty()) break;
        const size_t b = starts[pick(starts.size())];
        size_t end = b;
        while (end < s.size() && (std::isalnum(static_cast<unsigned char>(s[end])) || s[end] == '.' || s[end] == '-' ||
                                  s[end] == '+'))
          ++end;
        s.replace(b, end - b, kNumbers[pick(kNumbers.size())]);
        break;
      }
      case 3:  // cut a range
        if (!s.empty()) {
          const size_t b = pick(s.size());
          s.erase(b, 1 + pick(std::min<size_t>(64, s.size() - b)));
        }
        break;
      case 4:  // repeat a range
        if (!s.empty() && s.size() < 65536) {
          const size_t b = pick(s.size());
          const std::string piece = s.substr(b, 1 + pick(64));
          s.insert(pick(s.size() + 1), piece);
        }
        break;
      case 5:  // truncate
        s.resize(pick(s.size() + 1));
        break;
      case 6:  // splice another input's range in
        if (!other.empty()) {
          const size_t b = pick(other.size());
          s.insert(pick(s.size() + 1), other.substr(b, 1 + pick(256)));
        }
        break;
      default:  // insert random bytes
        for (size_t n = 1 + pick(8); n > 0; --n) s.insert(s.begin() + static_cast<std::ptrdiff_t>(pick(s.size() + 1)), static_cast<char>(rng()));
        break;
    }
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  std::vector<fs::path> files;
  long mutants = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--mutate" && i + 1 < argc) {
      mutants = std::strtol(argv[++i], nullptr, 10);
      continue;
    }
    std::error_code ec;
    if (fs::is_directory(arg, ec)) {
      for (const auto& e : fs::recursive_directory_iterator(arg))
        if (e.is_regular_file()) files.push_back(e.path());
    } else if (fs::is_regular_file(arg, ec)) {
      files.push_back(arg);
    }  // a missing folder: no regression inputs for this target yet
  }
  std::sort(files.begin(), files.end());
  std::vector<std::string> inputs;
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    inputs.emplace_back((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  g_last_input_path = fs::path(argv[0]).filename().string() + ".last_input";
  for (const auto& bytes : inputs) runOne(bytes);
  std::mt19937_64 rng(/*seed=*/20261217);
  long ran = 0;
  for (size_t k = 0; k < inputs.size() && mutants > 0; ++k) {
    std::string current = inputs[k];
    for (long m = 0; m < mutants; ++m, ++ran) {
      // Walk away from the seed for a while (mutants of mutants), then start again from it.
      if (m % 16 == 0) current = inputs[k];
      current = mutate(current, inputs[static_cast<size_t>(rng() % inputs.size())], rng);
      runOne(current);
    }
  }
  std::error_code ec;
  fs::remove(g_last_input_path, ec);
  std::printf("replayed %zu input(s), ran %ld mutant(s)\n", inputs.size(), ran);
  return inputs.empty() ? 1 : 0;
}
