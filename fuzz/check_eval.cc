// Eval records (`tongs eval merge` and `replay` read them back): attempts.jsonl, rounds.jsonl and
// run.json's config. Contract: the parser returns records or throws kInvalidInput, and what it
// accepts is canonical: writing the parsed records and parsing them again gives the same text.
#include <string>
#include <vector>

#include "fuzz/check_common.h"
#include "sim/eval.h"

namespace tongs::fuzz {

bool FuzzEvalRecord(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto expect_invalid = [](const Error& e) {
    if (e.code() != ErrorCode::kInvalidInput)
      Finding("eval_record", std::string("error with code ") + std::to_string(static_cast<int>(e.code())) + ": " +
                                 e.what());
  };
  bool accepted = false;
  return detail::GuardReader("eval_record", [&] {
    RunRecords run;
    try {
      run.attempts = ParseAttemptsJsonl(text, "fuzz.jsonl");
      accepted = true;
    } catch (const Error& e) {
      expect_invalid(e);
    }
    if (accepted) {
      const std::string once = AttemptsJsonl(run);
      RunRecords again;
      try {
        again.attempts = ParseAttemptsJsonl(once, "written");
      } catch (const Error& e) {
        Finding("eval_record", std::string("written attempts do not parse: ") + e.what());
      }
      if (AttemptsJsonl(again) != once) Finding("eval_record", "attempt record round trip differs");
    }
    bool rounds_ok = false;
    try {
      run.rounds = ParseRoundsJsonl(text, "fuzz.jsonl");
      rounds_ok = true;
    } catch (const Error& e) {
      expect_invalid(e);
    }
    if (rounds_ok && ParseRoundsJsonl(RoundsJsonl(run), "written").size() != run.rounds.size())
      Finding("eval_record", "round record round trip lost records");
    bool config_ok = false;
    try {
      const EvalConfig c = ParseEvalConfigJson(text, "fuzz.json");
      config_ok = true;
      if (EvalConfigJson(ParseEvalConfigJson(EvalConfigJson(c), "written")) != EvalConfigJson(c))
        Finding("eval_record", "eval config round trip differs");
    } catch (const Error& e) {
      if (config_ok) throw;
      expect_invalid(e);
    }
    // An empty file is a valid run without records; "accepted" means records were read.
    return (accepted && !run.attempts.empty()) || (rounds_ok && !run.rounds.empty()) || config_ok;
  });
}

}  // namespace tongs::fuzz
