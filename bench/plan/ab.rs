//! Alternates two builds of `arm_bench` (say, one per commit) in many short runs and prints each
//! one's median and the median of the paired ratios (`cargo run --release -p pgvl-plan-bench --bin
//! ab -- OLD NEW [ROUNDS]`): the machine's drifting speed hits both alike, which two separate
//! runs cannot promise. Each run is `ONLY=$ONLY` (default `certified`) on `$PROBLEMS` (default
//! `target/ompl-bench/problems-n200-s0.json`) with `$REPEATS` (default 3) seeds.

use std::process::Command;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One run of `bin`: the median it prints, in ms.
fn run(bin: &str, only: &str, problems: &str, repeats: &str) -> f64 {
    let out = Command::new(bin)
        .args(["200", repeats])
        .env("ONLY", only)
        .env("PROBLEMS", problems)
        .output()
        .unwrap_or_else(|e| panic!("{bin}: {e}"));
    let text = String::from_utf8_lossy(&out.stdout);
    // "...: median over problems and N seeds 0.0213 ms"
    let words: Vec<&str> = text.split_whitespace().collect();
    words.iter().rev().nth(1).and_then(|w| w.parse().ok()).unwrap_or_else(|| panic!("{bin} printed {text:?}"))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [old, new] = [0, 1].map(|i| args.get(i).cloned().expect("usage: ab OLD NEW [ROUNDS]"));
    let rounds: usize = args.get(2).map_or(20, |r| r.parse().expect("ROUNDS: a number"));
    let var = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let (only, problems) =
        (var("ONLY", "certified"), var("PROBLEMS", "target/ompl-bench/problems-n200-s0.json"));
    let repeats = var("REPEATS", "3");
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for i in 0..rounds {
        // Which goes first alternates.
        if i % 2 == 0 {
            a.push(run(&old, &only, &problems, &repeats));
            b.push(run(&new, &only, &problems, &repeats));
        } else {
            b.push(run(&new, &only, &problems, &repeats));
            a.push(run(&old, &only, &problems, &repeats));
        }
    }
    let ratios: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y / x).collect();
    println!(
        "{only}, {rounds} rounds: OLD median {:.4} ms, NEW median {:.4} ms, NEW/OLD paired median ratio {:.3}",
        median(a),
        median(b),
        median(ratios)
    );
}
