//! Two methods compared on the same specimens, trial for trial: the discordant pairs and the
//! exact McNemar test on them (a two-sided binomial test of the discordant pairs at ½).

use serde::{Deserialize, Serialize};

/// The outcomes of two methods, A and B, on the same trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Paired {
    /// Trials both succeeded on.
    pub both: u64,
    /// Trials only A succeeded on.
    pub only_a: u64,
    /// Trials only B succeeded on.
    pub only_b: u64,
    /// Trials neither succeeded on.
    pub neither: u64,
}

impl Paired {
    /// Counts the pairs of `(a succeeded, b succeeded)`.
    pub fn of(pairs: impl IntoIterator<Item = (bool, bool)>) -> Self {
        let mut p = Paired::default();
        for pair in pairs {
            match pair {
                (true, true) => p.both += 1,
                (true, false) => p.only_a += 1,
                (false, true) => p.only_b += 1,
                (false, false) => p.neither += 1,
            }
        }
        p
    }

    /// Trials compared.
    pub fn trials(&self) -> u64 {
        self.both + self.only_a + self.only_b + self.neither
    }

    /// The exact McNemar test's two-sided p: the probability, were A and B alike, of discordant
    /// pairs at least this one-sided (1 with no discordant pair).
    pub fn mcnemar_p(&self) -> f64 {
        let n = self.only_a + self.only_b;
        let k = self.only_a.min(self.only_b);
        // P(X ≤ k) for X ~ Bin(n, ½), summed in logs: n reaches the thousands.
        let ln_half_n = n as f64 * 0.5f64.ln();
        let mut ln_choose = 0.0; // ln C(n, 0)
        let mut tail = 0.0;
        for i in 0..=k {
            if i > 0 {
                ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
            }
            tail += (ln_choose + ln_half_n).exp();
        }
        (2.0 * tail).min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn discordant(only_a: u64, only_b: u64) -> Paired {
        Paired {
            only_a,
            only_b,
            ..Paired::default()
        }
    }

    #[test]
    fn exact_p_matches_the_binomial_by_hand() {
        // No discordant pair: nothing tells the methods apart.
        assert_eq!(discordant(0, 0).mcnemar_p(), 1.0);
        // 5 against 0: 2 · ½⁵.
        assert!((discordant(5, 0).mcnemar_p() - 0.0625).abs() < 1e-12);
        // 6 against 1: 2 · (1 + 7) / 2⁷.
        assert!((discordant(1, 6).mcnemar_p() - 0.125).abs() < 1e-12);
        // 3 against 3 and 4 against 3 cap at 1.
        assert!((discordant(3, 3).mcnemar_p() - 1.0).abs() < 1e-12);
        assert!((discordant(4, 3).mcnemar_p() - 1.0).abs() < 1e-12);
        // 20 against 2: 2 · (1 + 22 + 231) / 2²² (R: binom.test(2, 22)$p.value).
        let p = discordant(20, 2).mcnemar_p();
        assert!((p - 2.0 * 254.0 / 4_194_304.0).abs() < 1e-15, "{p}");
        // Symmetric, and concordant pairs change nothing.
        assert_eq!(discordant(2, 20).mcnemar_p(), p);
        let with_concordant = Paired {
            both: 70,
            neither: 8,
            ..discordant(20, 2)
        };
        assert_eq!(with_concordant.mcnemar_p(), p);
        assert_eq!(with_concordant.trials(), 100);
    }

    #[test]
    fn a_thousand_discordant_pairs_do_not_overflow() {
        let p = discordant(600, 400).mcnemar_p();
        assert!(p > 0.0 && p < 1e-9, "{p}");
        assert!((discordant(500, 500).mcnemar_p() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn counts_each_kind_of_pair() {
        let p = Paired::of([
            (true, true),
            (true, false),
            (false, true),
            (false, false),
            (true, false),
        ]);
        assert_eq!(
            p,
            Paired {
                both: 1,
                only_a: 2,
                only_b: 1,
                neither: 1
            }
        );
    }
}
