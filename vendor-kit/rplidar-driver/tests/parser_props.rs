//! Property tests of the stream parser: arbitrary bytes never panic and yield only well-formed
//! measurements; a clean stream with corrupted, lost or inserted bytes costs a bounded number of
//! measurements and the parser resynchronises right after the damage.

use proptest::prelude::*;
use rplidar_driver::protocol::{CAPSULE_LEN, Cabin, Capsule, FULL_TURN_Q6, Measurement, encode_capsule, encode_node};
use rplidar_driver::stream::{ScanMode, StreamParser};

/// Node `k` of a clean standard stream: one per degree, distance 1000 + angle mm (so that a
/// measurement tells whether it is one that was sent).
fn node(k: usize) -> [u8; 5] {
    let a = (k % 360) as u32;
    encode_node(&Measurement { angle_q6: a * 64, distance_q2: (1000 + a) * 4, quality: 40, start: a == 0 })
}

fn is_sent(m: &Measurement) -> bool {
    m.angle_q6.is_multiple_of(64) && m.distance_q2 == (1000 + m.angle_q6 / 64) * 4
}

#[derive(Debug, Clone)]
enum Damage {
    Flip(usize, u8),
    Drop(usize),
    Insert(usize, u8),
}

fn apply(bytes: &mut Vec<u8>, damage: &[Damage]) -> usize {
    // Applied from the end so that positions stay meaningful; returns the last damaged offset.
    let mut sorted = damage.to_vec();
    sorted.sort_by_key(|d| {
        std::cmp::Reverse(match d {
            Damage::Flip(p, _) | Damage::Drop(p) | Damage::Insert(p, _) => *p,
        })
    });
    let mut last = 0;
    for d in sorted {
        match d {
            Damage::Flip(p, mask) => {
                let p = p % bytes.len();
                bytes[p] ^= mask.max(1);
                last = last.max(p);
            }
            Damage::Drop(p) => {
                let p = p % bytes.len();
                bytes.remove(p);
                last = last.max(p);
            }
            Damage::Insert(p, b) => {
                let p = p % bytes.len();
                bytes.insert(p, b);
                last = last.max(p);
            }
        }
    }
    last
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (0usize..20_000, any::<u8>()).prop_map(|(p, m)| Damage::Flip(p, m)),
        (0usize..20_000).prop_map(Damage::Drop),
        (0usize..20_000, any::<u8>()).prop_map(|(p, b)| Damage::Insert(p, b)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_and_yield_well_formed_measurements(
        bytes in proptest::collection::vec(any::<u8>(), 0..3000),
        chunk in 1usize..200,
        express in any::<bool>(),
    ) {
        let mode = if express { ScanMode::Express } else { ScanMode::Standard };
        let mut p = StreamParser::new(mode);
        let mut n = 0u64;
        for (i, c) in bytes.chunks(chunk).enumerate() {
            p.push(c, 1_000_000 + i as u64 * 1000, 87, |s| {
                assert!(s.m.angle_q6 < FULL_TURN_Q6);
                assert!(s.m.distance_q2 <= 0xFFFF * 4);
                n += 1;
            });
        }
        prop_assert_eq!(p.stats().samples, n);
    }

    #[test]
    fn a_damaged_standard_stream_loses_little_and_recovers_right_after_the_damage(
        damage in proptest::collection::vec(damage(), 1..6),
        chunk in 1usize..300,
    ) {
        let nodes = 4000; // 20 000 bytes
        let mut bytes: Vec<u8> = (0..nodes).flat_map(node).collect();
        let last = apply(&mut bytes, &damage);
        let mut p = StreamParser::new(ScanMode::Standard);
        let mut out = Vec::new();
        for c in bytes.chunks(chunk) {
            p.push(c, 0, 0, |s| out.push(s.m));
        }
        let wrong: Vec<_> = out.iter().filter(|m| !is_sent(m)).collect();
        // A damaged node can pass every check only by luck. A dropped or inserted byte shifts
        // the framing of the nodes after it until the parser resynchronises, and two shifted
        // nodes can both pass (seen: one drop, two wrong; the regression file keeps that case).
        prop_assert!(wrong.len() <= 2 * damage.len(), "{} wrong of {}: {:?}", wrong.len(), out.len(), wrong);
        // Each damage costs a handful of nodes at most.
        prop_assert!(out.len() + 8 * damage.len() + 2 >= nodes, "{} of {nodes}", out.len());
        // After the last damage, every node comes out, in order, one degree apart.
        // (insertions and drops before it shift the offset by at most one byte each)
        let resume_node = last / 5 + damage.len() + 4;
        let tail: Vec<u32> = out.iter().map(|m| m.angle_q6 / 64).collect();
        let expected_tail: Vec<u32> = (resume_node..nodes - 1).map(|k| (k % 360) as u32).collect();
        prop_assert!(tail.ends_with(&expected_tail), "no clean tail after node {resume_node}");
    }

    #[test]
    fn a_damaged_express_stream_drops_the_damaged_capsules_only(
        damage in proptest::collection::vec(damage(), 1..4),
        chunk in 1usize..300,
    ) {
        let count = 240; // 20 160 bytes
        let mut bytes = Vec::new();
        for k in 0..count {
            let start = ((k * 16) % 360) as u16 * 64;
            let cab = Cabin { distance1_mm: 2000 + (k % 7) as u16, distance2_mm: 2500, dtheta1_q3: 0, dtheta2_q3: 0 };
            bytes.extend_from_slice(&encode_capsule(&Capsule { start_angle_q6: start, new_scan: k == 0, cabins: [cab; 16] }));
        }
        let last = apply(&mut bytes, &damage);
        let mut p = StreamParser::new(ScanMode::Express);
        let mut out = Vec::new();
        for c in bytes.chunks(chunk) {
            p.push(c, 0, 0, |s| out.push(s.m));
        }
        // The checksum catches every damaged capsule: what comes out was sent.
        for m in &out {
            prop_assert!(m.distance_q2 == 10_000 || (8000..8000 + 7 * 4).contains(&m.distance_q2), "{m:?}");
            prop_assert_eq!(m.angle_q6 % 32, 0, "0.5 degree grid");
        }
        // Each damage costs at most three capsules (the damaged one, its neighbours' interpolation).
        prop_assert!(out.len() >= (count - 1 - 3 * damage.len()) * 32, "{} measurements", out.len());
        let _ = (last, CAPSULE_LEN);
    }
}
