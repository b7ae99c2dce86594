//! `pegsim-bench-peer`: the second process of the transport benchmark; see
//! [`pegsim_bench::peer`]. Started by the benchmark runner, not by hand (`--help` says how).

fn main() -> std::process::ExitCode {
    pegsim_bench::peer::main()
}
