"""Low-discrepancy sample pairs and triples: shuffled, Owen-scrambled Sobol points, one sequence
per pixel and dimension pair ("padded"), after Burley 2020, "Practical Hash-based Owen Scrambling".

For lane j with pixel p and sample index i (0, 1, 2, ... within the pixel), pair d is

    k = S(i; h(p, d))                           shuffle: nested uniform scramble of the index
    (u0, u1) = (O(x0(k); h0), O(x1(k); h1))     [triple(d): and u2 = O(x2(k); h2)]

with x0, x1, x2 the first three Sobol dimensions (x0 = van der Corput), O a hash-based nested
uniform (Owen) scramble and h, h0, h1, h2 hashes of (p, d). Each pair is a randomised
(0,2)-sequence: any 2^m consecutive samples of a pixel starting at a multiple of 2^m are a
(0,m,2)-net, whatever the number of samples rendered (progressive), and every value is uniform on
[0, 1) (unbiased); a triple is a (1,3)-sequence (Sobol's first three dimensions have t = 1), so
its third number is stratified in 1-D and, with the pair, in 3-D up to a factor 2.

The arithmetic works in the bit-reversed space where Owen scrambling is a Laine-Karras style
hash (each bit flipped by a function of the bits below it), in 16 bits (uint16, exactly the low
16 bits of the 32-bit computation, i.e. the 16 leading digits):

- the shuffle scrambles rev(i), precomputed once per sampler, giving r = rev(k);
- tables indexed by r give k = rev(r) (= rev(x0)) and rev(x1), rev(x2) (Sobol matrices), so no
  bit reversal is computed per pair; rev(x1) of a 16-bit k fits in 16 bits;
- each output is scrambled there with Vegdahl's improved LK hash (the FastOwenScrambler of
  pbrt-v4 and Cycles' reversed_bit_owen; psychopath.io/post/2021_01_30_building_a_better_lk_hash)
  and turned into a float by one table look-up (rev16(R) / 2^16), plus 8 bits below 2^-16 from
  an independent source, so that values are 24-bit fractions uniform on [0, 1), exact in float32.

Sample indices >= 2^16 (65536 samples of one pixel) start an independently scrambled sequence per
block of 2^16 (the block number is hashed into the pixel's key): nets up to 2^16 points.
"""
from __future__ import annotations

import numpy as np

U16, U32 = np.uint16, np.uint32
BITS = 16  # digits per value from the scrambled sequence; 8 more below them
_INV_2_16 = np.float32(2.0 ** -16)
_INV_2_24 = np.float32(2.0 ** -24)
_NEXT = U32(0x85EBCA6B)  # chains one pair's seed words: w_(j+1) = hash(w_j ^ _NEXT)


def reverse_bits(x: np.ndarray) -> np.ndarray:
    """Bit reversal of uint32 values: swap adjacent bits, pairs, nibbles, then the bytes."""
    x = np.asarray(x, dtype=U32)
    x = ((x >> U32(1)) & U32(0x55555555)) | ((x & U32(0x55555555)) << U32(1))
    x = ((x >> U32(2)) & U32(0x33333333)) | ((x & U32(0x33333333)) << U32(2))
    x = ((x >> U32(4)) & U32(0x0F0F0F0F)) | ((x & U32(0x0F0F0F0F)) << U32(4))
    return x.byteswap()


def hash_u32(x: np.ndarray) -> np.ndarray:
    """A bijective 32-bit integer hash (Wellons' lowbias32: xorshift-multiply, two rounds); a new array."""
    x = np.array(x, dtype=U32)
    return _hash_in_place(x, np.empty_like(x))


def _hash_in_place(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """hash_u32 of the uint32 array x, in x (t: scratch of its shape)."""
    for shift, mult in ((16, 0x7FEB352D), (15, 0x846CA68B)):
        np.right_shift(x, U32(shift), out=t)
        x ^= t
        x *= U32(mult)
    np.right_shift(x, U32(16), out=t)
    x ^= t
    return x


def sobol1_reversed(k: np.ndarray) -> np.ndarray:
    """rev(x1(k)), the bit-reversed second Sobol dimension. Its direction numbers (polynomial x + 1)
    reversed are (1 + z)^j carry-less, whose bit l is binom(j, l) mod 2 = [l is a submask of j]
    (Lucas), so bit l of the result is the XOR of the index bits k_j over j superset of l: a
    superset-XOR transform over the 5 bits of the bit position, one shift-mask step per bit."""
    x = np.asarray(k, dtype=U32)
    for shift, mask in ((1, 0x55555555), (2, 0x33333333), (4, 0x0F0F0F0F), (8, 0x00FF00FF), (16, 0x0000FFFF)):
        x = x ^ ((x >> U32(shift)) & U32(mask))
    return x


def sobol_directions(a: int, m: list, count: int = 32) -> list:
    """The 32-bit direction numbers v_j = m_(j+1) 2^(31-j) of the Sobol dimension with primitive
    polynomial x^s + a_1 x^(s-1) + ... + 1 (the middle coefficients as the bits of a, a_1 highest)
    and initial numbers m (s of them, Joe and Kuo's tables), by the Bratley-Fox recurrence."""
    s, m = len(m), list(m)
    while len(m) < count:
        j, new = len(m), m[-s] ^ (m[-s] << s)
        for i in range(1, s):
            if a >> (s - 1 - i) & 1:
                new ^= m[j - i] << i
        m.append(new)
    return [mj << (31 - j) for j, mj in enumerate(m[:count])]


def sobol_values(k: np.ndarray, directions: list) -> np.ndarray:
    """x(k) as uint32 fractions: the XOR of the direction numbers of the index's set bits (slow;
    for tables and tests)."""
    k = np.asarray(k, dtype=np.int64)
    x = np.zeros(k.shape, dtype=U32)
    for j, v in enumerate(directions):
        x ^= np.where(k >> j & 1, U32(v), U32(0))
    return x


SOBOL2 = sobol_directions(1, [1, 3])  # the third dimension: x^2 + x + 1, m = (1, 3)


def _tables():
    """Indexed by r = rev16(k): k | rev16(x1(k)) << 16 (uint32), rev16(x2(k)) (uint16), and the
    float of a reversed value, rev16(r) / 2^16 (float32)."""
    r = np.arange(1 << BITS, dtype=U32)
    k = reverse_bits(r) >> U32(32 - BITS)
    x1 = sobol1_reversed(k)  # a 16-bit index has its second-dimension digits in the top 16 bits
    x2 = reverse_bits(sobol_values(k, SOBOL2[:BITS]))
    assert x1.max() < 1 << BITS and x2.max() < 1 << BITS
    return k | x1 << U32(BITS), x2.astype(U16), k.astype(np.float32) * _INV_2_16


_K_X1, _X2, _FLOAT = _tables()
_REV16 = _K_X1.astype(U16)  # k = rev16(r)


def owen_scramble(v: np.ndarray, add: np.ndarray, mul: np.ndarray) -> np.ndarray:
    """Nested uniform scramble of bit-reversed uint16 values, in place: bit j of the result is bit
    j of v xor a function of the bits below it, a random permutation within every aligned block of
    every power-of-two size. Vegdahl's LK hash mod 2^16 (add: any uint16, mul: odd)."""
    t = v * U16(0xADEA)
    v ^= t
    v += add
    v *= mul
    for c in (0x6C56, 0x2864):
        np.multiply(v, U16(c), out=t)
        v ^= t
    return v


def _to_float(reversed_value: np.ndarray, low: np.ndarray) -> np.ndarray:
    """float32 rev16(reversed_value) / 2^16 + low / 2^24 (low: uint16 < 256)."""
    u = np.take(_FLOAT, reversed_value)
    u += low.astype(np.float32) * _INV_2_24
    return u


class SobolSampler:
    """Pairs and triples for the lanes of one batch.

    pixel : (n,) int flat pixel indices; sample_index : (n,) int, the sample's number within its
    pixel; seed : the render seed. pair(d, lanes) gives dimension pair d for the lanes (indices
    into the batch, None for all), triple(d, lanes) the same pair and a third number. replicates
    R > 1: R independently scrambled sequences per pixel, sample i being number i // R of sequence
    i % R, so that the R sequence means are independent and their spread estimates the error of
    the pixel mean (Film.paired_error_variance for R = 2); each sequence then has 1/R of the
    samples, which costs some of the stratification.
    """

    def __init__(self, pixel: np.ndarray, sample_index: np.ndarray, seed: int, replicates: int = 1) -> None:
        base = hash_u32(np.array([seed & 0xFFFFFFFF], dtype=U32))[0]
        sample_index = np.asarray(sample_index, dtype=np.int64)
        self.pixel_hash = hash_u32(np.asarray(pixel, dtype=np.int64).astype(U32) ^ base)
        if replicates > 1:  # sample i is number i // R of replicate i % R, scrambled on its own
            self.pixel_hash = hash_u32(self.pixel_hash ^ hash_u32((sample_index % replicates).astype(U32) + U32(1)))
            sample_index = sample_index // replicates
        block = sample_index >> BITS
        if block.any():  # each block of 2^16 samples its own sequence
            self.pixel_hash = np.where(block > 0, hash_u32(self.pixel_hash ^ hash_u32(block.astype(U32))),
                                       self.pixel_hash)
        self.reversed_index = _REV16[sample_index & ((1 << BITS) - 1)]

    def _words(self, d: int, lanes, count: int) -> list:
        """count hashed uint32 words of (pixel, d) per lane, each split into (low, high) uint16."""
        w = self.pixel_hash if lanes is None else self.pixel_hash[lanes]
        w = w ^ U32((3 * d + 1) * 0x9E3779B9 & 0xFFFFFFFF)
        t = np.empty_like(w)
        words = []
        for j in range(count):
            if j:
                w = w ^ _NEXT
            _hash_in_place(w, t)
            words.append((w.astype(U16), (w >> U32(16)).astype(U16)))
        return words

    def _generate(self, d: int, lanes, third: bool) -> tuple:
        """Seeds: two hashed words of (pixel, d) (a third for a triple), 16-bit halves: the shuffle
        (add a, multiplier b), x0 (add c, multiplier a), x1 (add e, multiplier b) [x2: its own word].
        The 8 bits below 2^-16: those of r (x0: high byte, x1: low byte) [x2: its multiplier's high
        byte], each independent of the value it extends, which its add seed alone makes uniform."""
        (a, b), (c, e), *rest = self._words(d, lanes, 3 if third else 2)
        a_odd, b_odd = a | U16(1), b | U16(1)
        r = self.reversed_index.copy() if lanes is None else self.reversed_index[lanes]
        owen_scramble(r, a, b_odd)  # r = rev(k), k the shuffled index
        digits = np.take(_K_X1, r)  # rev(x0(k)) = k and rev(x1(k))
        u0 = _to_float(owen_scramble(digits.astype(U16), c, a_odd), r >> U16(8))
        u1 = _to_float(owen_scramble((digits >> U32(BITS)).astype(U16), e, b_odd), r & U16(0xFF))
        if not third:
            return u0, u1
        add2, mul2 = rest[0]
        return u0, u1, _to_float(owen_scramble(np.take(_X2, r), add2, mul2 | U16(1)), mul2 >> U16(8))

    def pair(self, d: int, lanes: np.ndarray | None = None):
        """(u0, u1) float32 (m,): dimension pair d, a (0,2)-sequence per pixel."""
        return self._generate(d, lanes, False)

    def triple(self, d: int, lanes: np.ndarray | None = None):
        """(u0, u1, u2) float32 (m,): pair(d) and a third number, together a (1,3)-sequence per pixel."""
        return self._generate(d, lanes, True)
