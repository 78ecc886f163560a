#pragma once
// Seeded, stateless 2-D gradient noise and fractal sums of it. Same seed and
// coordinates give the same value on every machine (integer hashing only).

#include <cstdint>

namespace touchdown::sim {

// Gradient (Perlin-style) noise in about [-1, 1], zero at integer lattice points.
double GradientNoise(double x, double y, uint64_t seed);

// Fractal Brownian motion: sum of `octaves` octaves of GradientNoise, the
// first with unit wavelength, each next at half the wavelength and `gain`
// times the amplitude; normalised to about [-1, 1].
double Fbm(double x, double y, int octaves, double gain, uint64_t seed);

// Ridged fractal noise in [0, 1]: sharp crests where the noise crosses zero.
double RidgedFbm(double x, double y, int octaves, uint64_t seed);

// A well-mixed 64-bit hash (splitmix64 finaliser).
uint64_t Hash64(uint64_t x);
// Uniform in [0, 1) from a hash of (a, b, seed).
double HashUniform(int64_t a, int64_t b, uint64_t seed);

}  // namespace touchdown::sim
