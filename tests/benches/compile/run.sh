#!/usr/bin/env bash
# Compile time of #[differentiable]: builds a scratch crate of N annotated
# functions (a magic-formula tyre with a loop, a branch, a closure and an
# iterator sum, each a little different; named tyre_k, as `f64` is not a
# good function name; every other one a method of the tyre struct with a
# Newton solve that breaks when converged) against this workspace's adrift,
# debug and release, and prints seconds per function. Not part of CI.
#   bash tests/benches/compile/run.sh [N]    (default 100)
set -euo pipefail
n=${1:-100}
root=$(cd "$(dirname "$0")/../../.." && pwd)
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/src"
cat > "$dir/Cargo.toml" <<TOML
[package]
name = "compile-time"
version = "0.0.0"
edition = "2024"
publish = false
[dependencies]
adrift = { path = "$root/core" }
[workspace]
TOML
{
  echo 'use adrift::{differentiable, Tangent};'
  echo '#[derive(Clone, Copy, Tangent)] pub struct T { pub b: f64, pub c: f64, pub e: f64, pub mu: f64 }'
  for k in $(seq 1 "$n"); do
    if [ $((k % 2)) -eq 0 ]; then
      cat <<RS
impl T {
    #[differentiable]
    pub fn slip_$k(&self, demand: f64) -> f64 {
        let mut s = 0.0;
        for _ in 0..30 {
            let x = self.b * s * $k.0;
            let r = self.mu * (self.c * x.atan()).sin() - demand;
            if r.abs() < 1e-13 {
                break;
            }
            s -= r / (self.mu * (self.c * x.atan()).cos() * self.c * self.b * $k.0 / (1.0 + x * x));
        }
        s
    }
}
RS
      continue
    fi
    cat <<RS
#[differentiable]
pub fn tyre_$k(alpha: [f64; 4], fz: f64, t: &T) -> f64 {
    let shape = |x: f64| (t.c * (x - t.e * (x - x.atan())).atan()).sin();
    let mut s = 0.0;
    for a in alpha {
        let x = t.b * a * $k.0;
        s += if x > 0.0 { -t.mu * fz * shape(x) } else { t.mu * fz * shape(-x) };
    }
    s + alpha.iter().map(|v| v * v).sum::<f64>()
}
RS
  done
} > "$dir/src/lib.rs"
export CARGO_TARGET_DIR="$dir/target"
cd "$dir"
# Dependencies first, so only the annotated crate is timed.
cargo build -q 2>/dev/null || true
cargo build -q --release 2>/dev/null || true
touch src/lib.rs
for profile in debug release; do
  flag=""; [ "$profile" = release ] && flag="--release"
  touch src/lib.rs
  start=$(date +%s.%N)
  cargo build -q $flag
  end=$(date +%s.%N)
  awk -v s="$start" -v e="$end" -v n="$n" -v p="$profile" \
    'BEGIN { printf "%-8s %3d functions: %6.2f s, %.3f s per function\n", p, n, e - s, (e - s) / n }'
done
