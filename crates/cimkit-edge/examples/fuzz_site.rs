//! A mutation fuzzer for what arrives off the wire: the checked-in test vectors, mutated (bits
//! flipped, bytes set, inserted, deleted, cut, spliced), go through `decode` and a site's
//! `receive`, and the site plans every so often on whatever got in. A panic is a bug: it stops
//! with the input that caused it (hex), to be kept as a regression test. Not run in CI:
//! `benchmarks/fuzz_edge.sh [SECONDS]` (default 600).
//!
//! cargo run --release -p cimkit-edge --example fuzz_site -- [SECONDS] [SEED]

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_edge::codec::decode;
use cimkit_edge::convert::Clock;
use cimkit_edge::messages::TimestampMs;
use cimkit_edge::site::{Site, SitePlanner};

/// The seeds: the module's test vectors (`name hex` per line).
fn seeds() -> Vec<Vec<u8>> {
    include_str!("../asn1/test-vectors-v1.txt")
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .filter_map(|l| l.split_once(' '))
        .map(|(_, hex)| (0..hex.len() / 2).map(|k| u8::from_str_radix(&hex[2 * k..2 * k + 2], 16).unwrap()).collect())
        .collect()
}

/// xorshift64*: enough randomness for mutations, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(rng: &mut Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    let mut b = seeds[rng.below(seeds.len())].clone();
    for _ in 0..=rng.below(4) {
        let at = rng.below(b.len().max(1));
        match rng.below(7) {
            0 if !b.is_empty() => b[at] ^= 1 << rng.below(8),
            1 if !b.is_empty() => b[at] = rng.next() as u8,
            2 => b.insert(at.min(b.len()), rng.next() as u8),
            3 if !b.is_empty() => {
                b.remove(at);
            }
            4 => b.truncate(at),
            5 => {
                let other = &seeds[rng.below(seeds.len())];
                let from = rng.below(other.len());
                b.truncate(at);
                b.extend_from_slice(&other[from..]);
            }
            _ if !b.is_empty() => {
                let n = rng.below(8).min(b.len() - at);
                let chunk = b[at..at + n].to_vec();
                b.splice(at..at, chunk);
            }
            _ => b.push(rng.next() as u8),
        }
    }
    b
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let seconds: u64 = args.next().map_or(600, |s| s.parse().expect("SECONDS: a whole number"));
    let mut rng = Rng(args.next().map_or(0x9e37_79b9_7f4a_7c15, |s| s.parse().expect("SEED: a number")) | 1);
    let seeds = seeds();
    assert!(!seeds.is_empty(), "no test vectors");
    let map = Arc::new(MapTables::new(builtin_map("ulm-lehr").expect("the built-in map")));
    let epoch_ms = 1_700_000_000_000;
    // The vectors' own site, so that what decodes reaches the site's state and its planner.
    let site_id = decode(&seeds[0]).expect("the test vectors decode").site.0;
    let mut site = Site::new(site_id, map.clone(), SitePlanner::opt(map), Clock { epoch_ms });
    let started = Instant::now();
    let (mut inputs, mut decoded, mut report) = (0u64, 0u64, started + Duration::from_secs(10));
    while started.elapsed() < Duration::from_secs(seconds) {
        let input = mutate(&mut rng, &seeds);
        let now = TimestampMs(epoch_ms + started.elapsed().as_millis() as u64);
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let ok = decode(&input).is_ok();
            site.receive(&input, now);
            if inputs % 1_000 == 0 {
                site.plan(now);
            }
            ok
        }));
        match outcome {
            Ok(ok) => decoded += u64::from(ok),
            Err(_) => {
                eprintln!("panic on input {} (after {inputs} inputs)", hex(&input));
                std::process::exit(1);
            }
        }
        inputs += 1;
        if Instant::now() >= report {
            let rate = inputs as f64 / started.elapsed().as_secs_f64();
            println!("{inputs} inputs ({rate:.0}/s), {decoded} decoded, site: {:?}", site.stats.dropped);
            report += Duration::from_secs(10);
        }
    }
    println!("{inputs} inputs in {seconds} s, {decoded} decoded, no panic");
}
