#pragma once
// True in a sanitizer build (scripts/sanitize.sh: ASan, UBSan with it, TSan). Speed targets
// (real-time factors, latencies) are checked only without one: instrumented code runs 2 to
// 20 times slower, which says nothing about optrack's own speed. Everything else is checked.
namespace optrack::testing {

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
inline constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif
#else
inline constexpr bool kSanitized = false;
#endif

}  // namespace optrack::testing
