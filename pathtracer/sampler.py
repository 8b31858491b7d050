"""Low-discrepancy sample pairs: shuffled, Owen-scrambled Sobol (0,2)-sequences, one per pixel
and dimension pair ("padded"), after Burley 2020, "Practical Hash-based Owen Scrambling".

For lane j with pixel p and sample index i (0, 1, 2, ... within the pixel), pair d is

    k = S(i; h(p, d, 0))                        shuffle: nested uniform scramble of the index
    (u0, u1) = (O(x0(k); h(p, d, 1)), O(x1(k); h(p, d, 2)))

with x0, x1 the first two Sobol dimensions (x0 = van der Corput), O a hash-based nested uniform
(Owen) scramble and h a hash. Each pair is a randomised (0,2)-sequence: any 2^m consecutive
samples of a pixel starting at a multiple of 2^m are a (0,m,2)-net, whatever the number of samples
rendered (progressive), and every value is uniform on [0, 1)^2 (unbiased). Different pairs and
pixels use independent-looking scrambles, so dimensions do not correlate. All arithmetic is
uint32 (wrapping multiplications); values are 24-bit fractions, exact in float32 and < 1.
"""
from __future__ import annotations

import numpy as np

U32 = np.uint32
_INV_2_24 = np.float32(2.0 ** -24)


def reverse_bits(x: np.ndarray) -> np.ndarray:
    """Bit reversal of uint32 values: swap adjacent bits, pairs, nibbles, then the bytes."""
    x = np.asarray(x, dtype=U32)
    x = ((x >> U32(1)) & U32(0x55555555)) | ((x & U32(0x55555555)) << U32(1))
    x = ((x >> U32(2)) & U32(0x33333333)) | ((x & U32(0x33333333)) << U32(2))
    x = ((x >> U32(4)) & U32(0x0F0F0F0F)) | ((x & U32(0x0F0F0F0F)) << U32(4))
    return x.byteswap()


def hash_u32(x: np.ndarray) -> np.ndarray:
    """A bijective 32-bit integer hash (xorshift-multiply, two rounds)."""
    x = np.asarray(x, dtype=U32).copy()
    x ^= x >> U32(16)
    x *= U32(0x7FEB352D)
    x ^= x >> U32(15)
    x *= U32(0x846CA68B)
    x ^= x >> U32(16)
    return x


def laine_karras(x: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Owen scramble of bit-reversed values: output bit j = input bit j xor f(bits below j), a
    random permutation within every aligned block of every power-of-two size."""
    x = x + seed
    x ^= x * U32(0x6C50B47C)
    x ^= x * U32(0xB82F1E52)
    x ^= x * U32(0xC7AFE638)
    x ^= x * U32(0x8D22F6E6)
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


def sobol_pair(index: np.ndarray, seed_shuffle, seed0, seed1):
    """(u0, u1) float32 in [0, 1): the shuffled, scrambled Sobol pair for uint32 sample indices."""
    k = reverse_bits(laine_karras(reverse_bits(index), seed_shuffle))  # nested uniform scramble of i
    # x0 = rev(k), so its scramble rev(LK(rev(x0))) is rev(LK(k))
    x0 = reverse_bits(laine_karras(k, seed0))
    x1 = reverse_bits(laine_karras(sobol1_reversed(k), seed1))
    return ((x0 >> U32(8)).astype(np.float32) * _INV_2_24,
            (x1 >> U32(8)).astype(np.float32) * _INV_2_24)


class SobolSampler:
    """Pairs for the lanes of one batch.

    pixel : (n,) int flat pixel indices; sample_index : (n,) int, the sample's number within its
    pixel; seed : the render seed. pair(d, lanes) gives dimension pair d for the lanes (indices
    into the batch, None for all). replicates R > 1: R independently scrambled sequences per
    pixel, sample i being number i // R of sequence i % R, so that the R sequence means are
    independent and their spread estimates the error of the pixel mean (Film.paired_error_variance
    for R = 2); each sequence then has 1/R of the samples, which costs some of the stratification.
    """

    def __init__(self, pixel: np.ndarray, sample_index: np.ndarray, seed: int, replicates: int = 1) -> None:
        base = hash_u32(np.array([seed & 0xFFFFFFFF], dtype=U32))[0]
        sample_index = np.asarray(sample_index, dtype=np.int64)
        self.pixel_hash = hash_u32(np.asarray(pixel, dtype=np.int64).astype(U32) ^ base)
        if replicates > 1:  # sample i is number i // R of replicate i % R, scrambled on its own
            self.pixel_hash = hash_u32(self.pixel_hash ^ hash_u32((sample_index % replicates).astype(U32) + U32(1)))
            sample_index = sample_index // replicates
        self.index = sample_index.astype(U32)

    def pair(self, d: int, lanes: np.ndarray | None = None):
        ph = self.pixel_hash if lanes is None else self.pixel_hash[lanes]
        index = self.index if lanes is None else self.index[lanes]
        key = U32((3 * d + 1) * 0x9E3779B9 & 0xFFFFFFFF)
        s = hash_u32(ph ^ key)  # three scramble seeds from one hash: odd multiples are distinct
        return sobol_pair(index, s, s * U32(0x68E31DA5), s * U32(0xB5297A4D))
