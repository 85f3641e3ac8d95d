//! Decoding hostile bytes never panics: 1,000,000+ random and mutated inputs,
//! each decoded as every sample type, must return `Ok` or `Err`.

#[allow(dead_code)] // shared with round_trip.rs and the root's handler fuzz
mod examples;

use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::schema;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INPUTS: usize = 1_000_000;

fn valid_encodings() -> Vec<Vec<u8>> {
    vec![
        codec::encode(&examples::arm_state()),
        codec::encode(&examples::image()),
        codec::encode(&examples::audio()),
        codec::encode(&examples::event()),
        codec::encode(&examples::agent_info()),
        codec::encode(&examples::sim_tick()),
        codec::encode(&examples::trial_features()),
        codec::encode(&examples::embedding()),
        codec::encode(&examples::trial_predictions()),
        codec::encode(&examples::clock_offset()),
    ]
}

#[test]
fn decoding_a_million_random_and_mutated_inputs_never_panics() {
    let schemas: Vec<String> = schema::all().into_iter().map(|(name, _)| name).collect();
    let seeds = valid_encodings();
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let (mut accepted, mut rejected) = (0usize, 0usize);
    for i in 0..INPUTS {
        let input = if i % 4 == 0 {
            let len = rng.random_range(0..256);
            (0..len).map(|_| rng.random()).collect()
        } else {
            let seed = &seeds[rng.random_range(0..seeds.len())];
            examples::mutate(&mut rng, seed)
        };
        for schema in &schemas {
            match AnySample::decode(schema, &input) {
                Ok(_) => accepted += 1,
                Err(_) => rejected += 1,
            }
        }
    }
    assert_eq!(accepted + rejected, INPUTS * schemas.len());
    // Mutations that keep a valid sample exist, but most inputs are garbage.
    assert!(rejected > INPUTS, "only {rejected} rejected");
    assert!(accepted > 0, "no mutated input was still valid");
}
