//! The `random` control condition's draw: as many contexts as the SCOT set of the round's
//! configuration has, drawn without replacement from every context of the condition's
//! complexity, with a seed of the participant and round. The same seed gives the same
//! contexts, so a draw stored at enrolment is the draw the pages and the API show.

use super::Study;
use super::bundle::{DemonstrationJson, demonstration_json, problem_for};
use super::plan::TeachingMethod;
use crate::game::Context;
use crate::teaching::{demonstration_pool, shown_order};
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sha2::{Digest, Sha256};
use std::collections::HashMap;

/// A round's seed, from the participant's own seed (drawn at enrolment from the server's
/// generator) and the round. Hashed, so that the draws of two rounds share nothing.
pub fn round_seed(participant_seed: i64, round: usize) -> i64 {
    let digest = Sha256::new().chain_update(b"coteach random demonstrations").chain_update(participant_seed.to_le_bytes()).chain_update((round as u64).to_le_bytes()).finalize();
    // SQLite's integers are signed; the seed is kept as the same 64 bits.
    i64::from_le_bytes(digest[..8].try_into().expect("8 bytes"))
}

/// The indices into `pool` of `count` contexts drawn with `seed` (all of them when the pool
/// is smaller), in the order a teaching set is shown.
pub fn draw(pool: &[Context], count: usize, seed: i64) -> Vec<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed as u64);
    let mut picked = sample(&mut rng, pool.len(), count.min(pool.len())).into_vec();
    picked.sort_by(|&a, &b| shown_order(&pool[a], &pool[b]));
    picked
}

/// Every context of one complexity with the robot's demonstration from it: what the random
/// control draws a configuration's demonstrations from.
pub struct DemonstrationPool {
    pub contexts: Vec<Context>,
    pub demonstrations: Vec<DemonstrationJson>,
}

impl DemonstrationPool {
    /// The pool's demonstration from the context of these counts.
    pub fn demonstration_of(&self, counts: &[u8]) -> Option<&DemonstrationJson> {
        self.contexts.iter().position(|c| c.counts.0 == counts).map(|i| &self.demonstrations[i])
    }
}

/// The pools of the study's random conditions, one per configuration and complexity.
pub fn pools(study: &Study) -> HashMap<(String, u8), DemonstrationPool> {
    let mut pools = HashMap::new();
    for k in study.conditions.iter().filter_map(|c| match c.method {
        TeachingMethod::Random { complexity } => Some(complexity),
        _ => None,
    }) {
        for cfg in &study.configurations {
            let pool = demonstration_pool(&problem_for(study, cfg), k);
            let demonstrations = pool.iter().map(|d| demonstration_json(&study.kinds, &d.context, &d.steps)).collect();
            pools.insert((cfg.name.clone(), k), DemonstrationPool { contexts: pool.into_iter().map(|d| d.context).collect(), demonstrations });
        }
    }
    pools
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::Kinds;
    use crate::teaching::contexts_of_complexity;

    fn pool() -> Vec<Context> {
        contexts_of_complexity(&Kinds::new(["duck", "lego", "cup"]).unwrap(), 2)
    }

    #[test]
    fn a_seed_draws_the_same_distinct_contexts_in_the_shown_order() {
        let pool = pool();
        assert_eq!(pool.len(), 26);
        let a = draw(&pool, 4, round_seed(7, 1));
        assert_eq!(a, draw(&pool, 4, round_seed(7, 1)));
        assert_eq!(a.len(), 4);
        let mut distinct = a.clone();
        distinct.dedup();
        assert_eq!(distinct.len(), 4);
        assert!(a.windows(2).all(|w| shown_order(&pool[w[0]], &pool[w[1]]).is_lt()));
        assert_eq!(draw(&pool, 40, 3).len(), 26, "never more than the pool");
    }

    #[test]
    fn rounds_and_participants_draw_apart() {
        let pool = pool();
        assert_ne!(round_seed(7, 0), round_seed(7, 1));
        assert_ne!(round_seed(7, 0), round_seed(8, 0));
        // Over many seeds every context is drawn, each about equally often.
        let mut seen = vec![0usize; pool.len()];
        for s in 0..2600 {
            for i in draw(&pool, 3, round_seed(s, 0)) {
                seen[i] += 1;
            }
        }
        // 2600 draws of 3 from 26: 300 each on average.
        assert!(seen.iter().all(|&n| (220..=380).contains(&n)), "{seen:?}");
    }
}
