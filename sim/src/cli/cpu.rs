//! The CPU check at start-up: a binary built for x86-64-v3 (`.cargo/config.toml`) on a
//! CPU without one of its instruction sets would stop later with an illegal instruction;
//! it stops at once instead, naming what is missing and how to build for the CPU.

/// The instruction sets this build was compiled to use, with the names Linux gives them
/// in `/proc/cpuinfo`'s `flags` (LZCNT is "abm" there).
const COMPILED: [(&str, bool); 9] = [
    ("avx", cfg!(target_feature = "avx")),
    ("avx2", cfg!(target_feature = "avx2")),
    ("fma", cfg!(target_feature = "fma")),
    ("bmi1", cfg!(target_feature = "bmi1")),
    ("bmi2", cfg!(target_feature = "bmi2")),
    ("f16c", cfg!(target_feature = "f16c")),
    ("abm", cfg!(target_feature = "lzcnt")),
    ("movbe", cfg!(target_feature = "movbe")),
    ("xsave", cfg!(target_feature = "xsave")),
];

/// The compiled-in instruction sets that `cpuinfo` (the text of `/proc/cpuinfo`) does not
/// list in its first `flags` line; none when it has no such line (not Linux's format).
pub fn missing(cpuinfo: &str) -> Vec<&'static str> {
    missing_of(&COMPILED, cpuinfo)
}

/// [`missing`] for the sets `compiled` (name, whether the build uses it).
fn missing_of(compiled: &[(&'static str, bool)], cpuinfo: &str) -> Vec<&'static str> {
    let Some(flags) = cpuinfo
        .lines()
        .find_map(|l| l.strip_prefix("flags").map(str::trim_start))
        .and_then(|rest| rest.strip_prefix(':'))
    else {
        return Vec::new();
    };
    let have: Vec<&str> = flags.split_whitespace().collect();
    compiled
        .iter()
        .filter(|(name, used)| *used && !have.contains(name))
        .map(|(name, _)| *name)
        .collect()
}

/// `Err` with the message to print when this CPU lacks an instruction set the build uses
/// (read from the first 1 MiB of `/proc/cpuinfo`; where that cannot be read, nothing is
/// checked).
pub fn check() -> Result<(), String> {
    if !COMPILED.iter().any(|(_, compiled)| *compiled) {
        return Ok(());
    }
    let Ok(file) = std::fs::File::open("/proc/cpuinfo") else {
        return Ok(());
    };
    let mut text = String::new();
    if std::io::Read::read_to_string(&mut std::io::Read::take(file, 1 << 20), &mut text).is_err() {
        return Ok(());
    }
    let missing = missing(&text);
    if missing.is_empty() {
        return Ok(());
    }
    Err(format!(
        "this docksim was built for x86-64-v3 (.cargo/config.toml) and this CPU lacks {}: \
         rebuild it for baseline x86-64 with RUSTFLAGS=\"-C target-cpu=x86-64\" cargo build \
         --release -p sim --bin docksim",
        missing.join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cpu_without_a_compiled_set_is_named_and_one_with_all_passes() {
        // An explicit build, so that the test means the same under any build flags.
        let v3 = [
            ("avx", true),
            ("avx2", true),
            ("fma", true),
            ("sse4a", false),
        ];
        let all = "processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma\nflags\t\t: none\n";
        assert!(missing_of(&v3, all).is_empty());
        let old = "processor\t: 0\nflags\t\t: fpu sse2 sse4_2 avx xsave\n";
        assert_eq!(missing_of(&v3, old), ["avx2", "fma"]);
        // Only the first flags line counts, and a set the build does not use is not asked.
        let later = "flags\t\t: avx\nflags\t\t: avx avx2 fma\n";
        assert_eq!(missing_of(&v3, later), ["avx2", "fma"]);
        // Not Linux's format: nothing to check.
        assert!(missing_of(&v3, "Features\t: neon\n").is_empty());
        // This build's own list: on this (x86-64-v3-capable) machine's cpuinfo, nothing.
        if let Ok(text) = std::fs::read_to_string("/proc/cpuinfo") {
            assert!(missing(&text).is_empty(), "{:?}", missing(&text));
        }
    }
}
