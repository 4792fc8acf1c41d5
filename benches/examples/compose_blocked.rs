//! How close the blocked solve ([`compose::Solve::Blocked`]) comes to the exact one and to
//! the run-time blend it approximates:
//!
//! `cargo run --release -p benches --example compose_blocked -- POLICY...` composes the policy
//! files both ways (or `-- --synthetic K` K synthetic policies of 300 atoms), and prints each
//! one's time and model order, and the mean distance of each composite's action from the
//! blend's ([`compose::Mixture`]) at every pooled atom and at states 0.2 off each atom (+0.2
//! on even coordinates, -0.2 on odd ones).

use std::time::Instant;

use compose::{ComposeOptions, Shares, Solve};
use knaf::Knaf;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let policies: Vec<Knaf> = match args.first().map(String::as_str) {
        None => return Err("usage: compose_blocked POLICY... | --synthetic K".into()),
        Some("--synthetic") => {
            let k = args.get(1).ok_or("--synthetic K")?.parse()?;
            benches::synthetic_policies(k, 300, 0)
        }
        Some(_) => args
            .iter()
            .map(|p| knaf::load_model(std::path::Path::new(p)))
            .collect::<std::result::Result<_, _>>()?,
    };
    let refs: Vec<&Knaf> = policies.iter().collect();
    let shares = Shares::default();
    for solve in [Solve::Exact, Solve::blocked()] {
        let opts = ComposeOptions::default()
            .solve(solve)
            .memory_limit(u64::MAX);
        let start = Instant::now();
        let c = compose::compose(&refs, &opts)?;
        let secs = start.elapsed().as_secs_f64();
        let (mut at, mut off, mut count) = (0.0, 0.0, 0.0);
        for p in &policies {
            for (atom, _) in p.expansion().iter() {
                for shift in [0.0, 0.2] {
                    let s: Vec<f64> = atom
                        .iter()
                        .enumerate()
                        .map(|(i, x)| if i % 2 == 0 { x + shift } else { x - shift })
                        .collect();
                    let g = shares.at(&refs, &s);
                    let blend: f64 = refs
                        .iter()
                        .zip(&g)
                        .map(|(p, g)| g * p.expansion().eval(&s)[1])
                        .sum();
                    let gap = (c.expansion().eval(&s)[1] - blend).abs();
                    if shift == 0.0 {
                        at += gap;
                        count += 1.0;
                    } else {
                        off += gap;
                    }
                }
            }
        }
        println!(
            "{solve:?}: {secs:.3} s, {} atoms; mean |pi - blend| {:.4} at the pooled atoms, {:.4} \
             off them",
            c.model_order(),
            at / count,
            off / count
        );
    }
    Ok(())
}
