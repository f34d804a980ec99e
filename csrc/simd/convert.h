// Storage types against compute types (included by simd.h after the backend): a kernel
// templated on its storage type S (float, double, bf16, fp16; csrc/half.h) computes in
// compute_t<S> (float for the 16-bit types) and reaches memory through Io<S>, which has
// the Vec<T> memory interface (loadu, load_n, load_part, storeu, store_n, store_part,
// stream) with S in memory and Vec<compute_t<S>> in registers, plus the scalar
// conversions get/put. For S == compute_t<S> it is Vec<T> itself.
//
// Rounding: the scalar conversions of csrc/half.h (exact widening; rounding to nearest
// even, as torch's own conversions). The vector paths give bitwise the scalar results:
// - avx2: F16C vcvtph2ps / vcvtps2ph for fp16, 16-bit shifts with the rounding
//   increment in integer lanes for bf16;
// - avx512 (AVX512F only: vcvtph2ps / vcvtps2ph zmm, vpmovdw), UNVERIFIED: compiled
//   but never run here (no AVX-512 CPU); AVX512-BF16/FP16 instructions are not used;
// - portable and neon: the scalar conversions lane by lane (through an L1 buffer).
#pragma once

namespace edgestereo {
namespace simd {
namespace ES_ISA_NS {
namespace {

using ::edgestereo::compute_t;
using ::edgestereo::from_compute;
using ::edgestereo::to_compute;

// Whole vectors of a 16-bit type: lanes [0, N) from / to p.
#if ES_ISA == ES_ISA_AVX2
inline __m256 load_vec(const bf16* p) {
  const __m128i h = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
  return _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_cvtepu16_epi32(h), 16));
}
inline __m256 load_vec(const fp16* p) {
  return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
}
inline __m128i pack_bf16(__m256 v) {
  const __m256i u = _mm256_castps_si256(v);
  const __m256i odd = _mm256_and_si256(_mm256_srli_epi32(u, 16), _mm256_set1_epi32(1));
  __m256i r = _mm256_srli_epi32(_mm256_add_epi32(u, _mm256_add_epi32(odd, _mm256_set1_epi32(0x7fff))), 16);
  const __m256i nan = _mm256_castps_si256(_mm256_cmp_ps(v, v, _CMP_UNORD_Q));
  r = _mm256_blendv_epi8(r, _mm256_set1_epi32(0x7fc0), nan);
  return _mm_packus_epi32(_mm256_castsi256_si128(r), _mm256_extracti128_si256(r, 1));
}
inline __m128i pack_fp16(__m256 v) { return _mm256_cvtps_ph(v, _MM_FROUND_TO_NEAREST_INT); }
inline void store_vec(bf16* p, __m256 v) { _mm_storeu_si128(reinterpret_cast<__m128i*>(p), pack_bf16(v)); }
inline void store_vec(fp16* p, __m256 v) { _mm_storeu_si128(reinterpret_cast<__m128i*>(p), pack_fp16(v)); }
inline void stream_vec(bf16* p, __m256 v) { _mm_stream_si128(reinterpret_cast<__m128i*>(p), pack_bf16(v)); }
inline void stream_vec(fp16* p, __m256 v) { _mm_stream_si128(reinterpret_cast<__m128i*>(p), pack_fp16(v)); }
#elif ES_ISA == ES_ISA_AVX512
// UNVERIFIED (no AVX-512 CPU here): the avx2 conversions widened to 16 lanes.
inline __m512 load_vec(const bf16* p) {
  const __m256i h = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
  return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(h), 16));
}
inline __m512 load_vec(const fp16* p) {
  return _mm512_cvtph_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
}
inline __m256i pack_bf16(__m512 v) {
  const __m512i u = _mm512_castps_si512(v);
  const __m512i odd = _mm512_and_si512(_mm512_srli_epi32(u, 16), _mm512_set1_epi32(1));
  __m512i r = _mm512_srli_epi32(_mm512_add_epi32(u, _mm512_add_epi32(odd, _mm512_set1_epi32(0x7fff))), 16);
  r = _mm512_mask_mov_epi32(r, _mm512_cmp_ps_mask(v, v, _CMP_UNORD_Q), _mm512_set1_epi32(0x7fc0));
  return _mm512_cvtepi32_epi16(r);
}
inline __m256i pack_fp16(__m512 v) { return _mm512_cvtps_ph(v, _MM_FROUND_TO_NEAREST_INT); }
inline void store_vec(bf16* p, __m512 v) { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), pack_bf16(v)); }
inline void store_vec(fp16* p, __m512 v) { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), pack_fp16(v)); }
inline void stream_vec(bf16* p, __m512 v) { _mm256_stream_si256(reinterpret_cast<__m256i*>(p), pack_bf16(v)); }
inline void stream_vec(fp16* p, __m512 v) { _mm256_stream_si256(reinterpret_cast<__m256i*>(p), pack_fp16(v)); }
#else
template <class S>
inline typename Vec<float>::R load_vec(const S* p) {
  alignas(64) float t[Vec<float>::N];
  for (int l = 0; l < Vec<float>::N; ++l) t[l] = to_compute(p[l]);
  return Vec<float>::load(t);
}
template <class S>
inline void store_vec(S* p, typename Vec<float>::R v) {
  alignas(64) float t[Vec<float>::N];
  Vec<float>::store(t, v);
  for (int l = 0; l < Vec<float>::N; ++l) p[l] = from_compute<S>(t[l]);
}
template <class S>
inline void stream_vec(S* p, typename Vec<float>::R v) {
  store_vec(p, v);
}
#endif

// Vec<compute_t<S>>'s memory interface over S in memory (see the top of the file).
template <class S>
struct Io {
  using T = compute_t<S>;
  using V = Vec<T>;
  using R = typename V::R;
  static constexpr int N = V::N;
  static constexpr bool kNative = std::is_same<S, T>::value;  // no conversion
  static constexpr int64_t kBytes = int64_t(N) * int64_t(sizeof(S));  // one vector in memory

  static T get(S v) { return to_compute(v); }
  static S put(T v) { return from_compute<S>(v); }

  static R loadu(const S* p) {
    if constexpr (kNative) {
      return V::loadu(p);
    } else {
      return load_vec(p);
    }
  }
  // Lanes [0, n) from p, the others 0; reads p[0, n) only.
  static R load_n(const S* p, int64_t n) {
    if constexpr (kNative) {
      return V::load_n(p, n);
    } else {
      alignas(64) T t[N] = {};
      for (int64_t l = 0; l < n && l < N; ++l) t[l] = get(p[l]);
      return V::load(t);
    }
  }
  // Lanes l in [lo, hi) from base[first + l], the others 0; reads those only.
  static R load_part(const S* base, int64_t first, int lo, int hi) {
    if constexpr (kNative) {
      return V::load_part(base, first, lo, hi);
    } else {
      alignas(64) T t[N] = {};
      for (int l = lo; l < hi; ++l) t[l] = get(base[first + l]);
      return V::load(t);
    }
  }
  static void storeu(S* p, R v) {
    if constexpr (kNative) {
      V::storeu(p, v);
    } else {
      store_vec(p, v);
    }
  }
  // Writes p[0, n) only.
  static void store_n(S* p, R v, int64_t n) {
    if constexpr (kNative) {
      V::store_n(p, v, n);
    } else {
      alignas(64) T t[N];
      V::store(t, v);
      for (int64_t l = 0; l < n && l < N; ++l) p[l] = put(t[l]);
    }
  }
  // Writes base[first + l] for l in [lo, hi) only.
  static void store_part(S* base, int64_t first, R v, int lo, int hi) {
    if constexpr (kNative) {
      V::store_part(base, first, v, lo, hi);
    } else {
      alignas(64) T t[N];
      V::store(t, v);
      for (int l = lo; l < hi; ++l) base[first + l] = put(t[l]);
    }
  }
  // Non-temporal store of a whole vector; p kBytes-aligned.
  static void stream(S* p, R v) {
    if constexpr (kNative) {
      V::stream(p, v);
    } else {
      stream_vec(p, v);
    }
  }
};

// dst[0, n) = src[0, n) converted (exactly to the compute type, rounded from it).
template <class From, class To>
inline void convert_n(const From* src, To* dst, int64_t n) {
  if constexpr (std::is_same<From, To>::value) {
    if (n > 0) std::memcpy(dst, src, size_t(n) * sizeof(From));
  } else if constexpr (std::is_same<To, compute_t<From>>::value) {  // widen
    using I = Io<From>;
    int64_t i = 0;
    for (; i + I::N <= n; i += I::N) I::V::storeu(dst + i, I::loadu(src + i));
    for (; i < n; ++i) dst[i] = I::get(src[i]);
  } else {  // round
    using I = Io<To>;
    int64_t i = 0;
    for (; i + I::N <= n; i += I::N) I::storeu(dst + i, I::V::loadu(src + i));
    for (; i < n; ++i) dst[i] = I::put(src[i]);
  }
}

}  // namespace
}  // namespace ES_ISA_NS
}  // namespace simd
}  // namespace edgestereo
