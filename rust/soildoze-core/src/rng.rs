//! The simulator's one pseudo-random generator: xoshiro256** seeded through SplitMix64.
//!
//! The design (docs/design.md) allows one source of randomness, the episode seed. Every consumer (terrain,
//! soil perturbation, ...) gets its own stream with [`Rng::fork`], so adding draws to one
//! consumer never shifts another's. No global state: the same seed gives the same bytes in
//! any process.

/// SplitMix64's increment (the golden ratio in 64-bit fixed point).
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function: a bijective mixer of one 64-bit word.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One SplitMix64 step: advances `state` and returns the next output.
#[inline]
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(GOLDEN);
    mix64(*state)
}

/// A xoshiro256** generator (Blackman and Vigna): fast, 256-bit state, passes BigCrush.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator whose state is the first four SplitMix64 outputs from `seed`, as the
    /// xoshiro authors recommend (never the all-zero state, since SplitMix64 outputs are
    /// distinct).
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        Self { s: [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)] }
    }

    /// A generator with this exact state (for reference vectors). The all-zero state is a
    /// fixed point that outputs zero forever and is refused.
    pub fn from_state(s: [u64; 4]) -> Self {
        assert!(s != [0; 4], "xoshiro256** state must not be all zero");
        Self { s }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), a multiple of 2^-53 (the top 53 bits, which are the best ones).
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi) (exactly `lo` when `lo == hi`).
    #[inline]
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Standard normal (mean 0, variance 1) by Box-Muller. Uses two uniforms per call and
    /// keeps no spare, so the state is all there is to a generator (forks stay simple).
    pub fn normal(&mut self) -> f64 {
        // 1 - u is in (0, 1]: the logarithm stays finite.
        let u1 = 1.0 - self.next_f64();
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// An independent generator for sub-stream `stream`, derived from this one's state and
    /// `stream` without advancing this one. Distinct streams of one parent get distinct
    /// seeds (the derivation is a bijection of `stream`).
    pub fn fork(&self, stream: u64) -> Rng {
        let mut h = mix64(stream.wrapping_add(GOLDEN));
        for &w in self.s.iter().rev() {
            h = mix64(w ^ h);
        }
        Rng::new(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_published_outputs() {
        // Seed 1234567: the reference sequence (Vigna's splitmix64.c, as on Rosetta Code).
        let mut s = 1234567u64;
        let got: Vec<u64> = (0..5).map(|_| splitmix64(&mut s)).collect();
        assert_eq!(
            got,
            [
                6457827717110365317,
                3203168211198807973,
                9817491932198370423,
                4593380528125082431,
                16408922859458223821
            ]
        );
        let mut s = 0u64;
        let got: Vec<u64> = (0..4).map(|_| splitmix64(&mut s)).collect();
        assert_eq!(got, [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F, 0xF88BB8A8724C81EC]);
    }

    #[test]
    fn xoshiro256starstar_matches_the_published_outputs() {
        // State {1, 2, 3, 4}: the reference implementation's outputs (rand_xoshiro's test).
        let mut r = Rng::from_state([1, 2, 3, 4]);
        let got: Vec<u64> = (0..10).map(|_| r.next_u64()).collect();
        assert_eq!(
            got,
            [
                11520,
                0,
                1509978240,
                1215971899390074240,
                1216172134540287360,
                607988272756665600,
                16172922978634559625,
                8476171486693032832,
                10595114339597558777,
                2904607092377533576
            ]
        );
    }

    #[test]
    fn new_seeds_the_state_with_splitmix64() {
        let mut s = 1234567u64;
        let state = [splitmix64(&mut s), splitmix64(&mut s), splitmix64(&mut s), splitmix64(&mut s)];
        let mut a = Rng::new(1234567);
        let mut b = Rng::from_state(state);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
    }

    #[test]
    fn same_seed_same_stream_other_seed_other_stream() {
        let mut a = Rng::new(42);
        let mut b = Rng::new(42);
        let mut c = Rng::new(43);
        let va: Vec<u64> = (0..1000).map(|_| a.next_u64()).collect();
        let vb: Vec<u64> = (0..1000).map(|_| b.next_u64()).collect();
        let vc: Vec<u64> = (0..1000).map(|_| c.next_u64()).collect();
        assert_eq!(va, vb);
        assert!(va.iter().zip(&vc).all(|(x, y)| x != y));
    }

    #[test]
    fn next_f64_is_uniform_in_the_unit_interval() {
        let mut r = Rng::new(7);
        let n = 200_000;
        let mut bins = [0usize; 10];
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let u = r.next_f64();
            assert!((0.0..1.0).contains(&u));
            bins[(u * 10.0) as usize] += 1;
            sum += u;
            sum2 += u * u;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        // Standard error of the mean is 0.29 / sqrt(n) = 6.5e-4; these bounds are ~8 sigma.
        assert!((mean - 0.5).abs() < 5e-3, "mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 5e-3, "variance {var}");
        // Each bin expects 20,000 with sd ~134; 1,000 is > 7 sd.
        for (i, &b) in bins.iter().enumerate() {
            assert!((b as i64 - 20_000).abs() < 1_000, "bin {i}: {b}");
        }
    }

    #[test]
    fn uniform_covers_its_range() {
        let mut r = Rng::new(3);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..10_000 {
            let x = r.uniform(-2.0, 5.0);
            assert!((-2.0..5.0).contains(&x));
            lo = lo.min(x);
            hi = hi.max(x);
        }
        assert!(lo < -1.99 && hi > 4.99);
        assert_eq!(r.uniform(1.5, 1.5), 1.5);
    }

    #[test]
    fn normal_has_unit_moments() {
        let mut r = Rng::new(11);
        let n = 200_000;
        let (mut sum, mut sum2, mut within1) = (0.0, 0.0, 0usize);
        for _ in 0..n {
            let z = r.normal();
            assert!(z.is_finite());
            sum += z;
            sum2 += z * z;
            within1 += usize::from(z.abs() < 1.0);
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        let p1 = within1 as f64 / n as f64;
        assert!((p1 - 0.6827).abs() < 0.005, "P(|z| < 1) = {p1}");
    }

    #[test]
    fn fork_does_not_advance_the_parent_and_is_deterministic() {
        let parent = Rng::new(99);
        let before = parent.clone();
        let mut f1 = parent.fork(1);
        assert_eq!(parent, before);
        let mut f1_again = Rng::new(99).fork(1);
        for _ in 0..100 {
            assert_eq!(f1.next_u64(), f1_again.next_u64());
        }
    }

    #[test]
    fn forks_are_independent_of_each_other_and_the_parent() {
        let mut parent = Rng::new(5);
        let streams: Vec<Vec<u64>> =
            (0..8).map(|k| parent.fork(k)).map(|mut r| (0..256).map(|_| r.next_u64()).collect()).collect();
        let own: Vec<u64> = (0..256).map(|_| parent.next_u64()).collect();
        for (i, a) in streams.iter().enumerate() {
            // No shared words at all (a coincidence has probability ~1e-14).
            assert!(a.iter().all(|x| !own.contains(x)), "stream {i} overlaps its parent");
            for b in &streams[i + 1..] {
                assert!(a.iter().all(|x| !b.contains(x)), "stream {i} overlaps another");
            }
        }
        // Weak correlation check between two streams' uniforms: |r| should be ~1/sqrt(n).
        let (mut a, mut b) = (Rng::new(5).fork(0), Rng::new(5).fork(1));
        let n = 100_000;
        let mut sab = 0.0;
        for _ in 0..n {
            sab += (a.next_f64() - 0.5) * (b.next_f64() - 0.5);
        }
        let corr = sab / n as f64 * 12.0;
        assert!(corr.abs() < 0.02, "correlation {corr}");
    }
}
