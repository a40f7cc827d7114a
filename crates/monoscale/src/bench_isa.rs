//! `monoscale bench nets --isa`: both sides of the PyTorch comparison held to one
//! instruction-set level on the same machine, so that an AVX-512 machine can stand in for the
//! AVX2-only CPUs most users have. PyTorch is restricted through its libraries' own switches
//! and its report checked; monoscale's level is its build's (the `avx512` cargo feature), so a
//! build that would go wider is refused rather than measured under a wrong name.

use anyhow::bail;
use clap::ValueEnum;
use serde_json::Value;

/// The widest instruction set a benchmark lets both sides use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum IsaLimit {
    /// Each side its best: whatever the CPU has.
    Widest,
    /// AVX2 + FMA, no AVX-512 (nor AVX10 or AMX).
    Avx2,
}

impl IsaLimit {
    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Widest => "widest",
            Self::Avx2 => "avx2",
        }
    }

    /// The environment that holds PyTorch to this level: ATen's vectorised kernels
    /// (`ATEN_CPU_CAPABILITY`), oneDNN's convolutions (`ONEDNN_MAX_CPU_ISA`) and MKL's
    /// matrix products (`MKL_ENABLE_INSTRUCTIONS`).
    pub fn torch_env(self) -> &'static [(&'static str, &'static str)] {
        match self {
            Self::Widest => &[],
            Self::Avx2 => &[
                ("ATEN_CPU_CAPABILITY", "avx2"),
                ("ONEDNN_MAX_CPU_ISA", "AVX2"),
                ("MKL_ENABLE_INSTRUCTIONS", "AVX2"),
            ],
        }
    }

    /// Refuses a monoscale build whose kernels go wider than the limit on this CPU
    /// (`kernels`: `monoscale_ops::instruction_set()`).
    pub fn check_monoscale(self, kernels: &str) -> anyhow::Result<()> {
        if self == Self::Avx2 && kernels == "avx512" {
            bail!(
                "--isa avx2: this monoscale build runs AVX-512 kernels on this CPU; build one \
                 without them (`cargo build --release -p monoscale --no-default-features`) and \
                 run that binary"
            );
        }
        Ok(())
    }

    /// Checks that the PyTorch twin's report (`isa`: ATen's capability and what oneDNN and
    /// MKL printed) shows the limit in effect; `Err` names the library that went wider.
    ///
    /// MKL names its instruction set only on Intel CPUs; elsewhere (an AMD EPYC prints
    /// `Intel(R) Architecture processors, …`) its line names none and is let through, as
    /// long as it names nothing wider. That costs the comparison nothing: the nets' inference
    /// and training step make no MKL call (`MKL_VERBOSE=1` over `bench/torch_nets.py`, torch
    /// 2.16: none; the convolutions are oneDNN's, checked here, the rest ATen's).
    pub fn check_torch(self, report: &Value) -> anyhow::Result<()> {
        if self == Self::Widest {
            return Ok(());
        }
        let isa = &report["isa"];
        let aten = isa["aten"].as_str().unwrap_or("none");
        if aten != "AVX2" {
            bail!("--isa avx2: PyTorch's ATen kernels report capability {aten}, not AVX2");
        }
        for library in ["onednn", "mkl"] {
            // A library that printed nothing is not built in (or not used) there.
            let Some(text) = isa[library].as_str() else {
                continue;
            };
            let wider = ["512", "AVX10", "AMX"].iter().any(|w| text.contains(w));
            let names_none = library == "mkl" && !["AVX", "SSE"].iter().any(|n| text.contains(n));
            if wider || !(text.contains("AVX2") || names_none) {
                bail!("--isa avx2: PyTorch's {library} reports `{text}`, not AVX2");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn avx2_refuses_avx512_kernels_on_either_side() {
        assert!(IsaLimit::Avx2.check_monoscale("avx512").is_err());
        assert!(IsaLimit::Avx2.check_monoscale("avx2").is_ok());
        assert!(IsaLimit::Widest.check_monoscale("avx512").is_ok());
        let restricted = json!({"isa": {"aten": "AVX2", "onednn": "Intel AVX2",
            "mkl": "Intel(R) Advanced Vector Extensions 2 (Intel(R) AVX2) enabled processors"}});
        assert!(IsaLimit::Avx2.check_torch(&restricted).is_ok());
        let onednn_wide = json!({"isa": {"aten": "AVX2",
            "onednn": "Intel AVX10.1 and Intel AMX with bfloat16", "mkl": null}});
        let err = IsaLimit::Avx2.check_torch(&onednn_wide).unwrap_err();
        assert!(err.to_string().contains("onednn"), "{err}");
        let aten_wide = json!({"isa": {"aten": "AVX512", "onednn": null, "mkl": null}});
        assert!(IsaLimit::Avx2.check_torch(&aten_wide).is_err());
        assert!(IsaLimit::Avx2.check_torch(&json!({})).is_err());
        assert!(IsaLimit::Widest.check_torch(&aten_wide).is_ok());
    }

    #[test]
    fn mkl_naming_no_instruction_set_passes_but_a_wider_one_does_not() {
        let on_amd = json!({"isa": {"aten": "AVX2", "onednn": "Intel AVX2",
            "mkl": "Intel(R) Architecture processors, Lnx 2.60GHz lp64 gnu_thread"}});
        assert!(IsaLimit::Avx2.check_torch(&on_amd).is_ok());
        let mkl_wide = json!({"isa": {"aten": "AVX2", "onednn": "Intel AVX2",
            "mkl": "Intel(R) Advanced Vector Extensions 512 (Intel(R) AVX-512) enabled processors"}});
        let err = IsaLimit::Avx2.check_torch(&mkl_wide).unwrap_err();
        assert!(err.to_string().contains("mkl"), "{err}");
        let mkl_sse = json!({"isa": {"aten": "AVX2", "onednn": "Intel AVX2",
            "mkl": "Intel(R) SSE4.2 enabled processors"}});
        assert!(IsaLimit::Avx2.check_torch(&mkl_sse).is_err());
        // oneDNN must still name AVX2: only MKL's silence is let through.
        let onednn_silent = json!({"isa": {"aten": "AVX2", "onednn": "Intel processors",
            "mkl": null}});
        assert!(IsaLimit::Avx2.check_torch(&onednn_silent).is_err());
    }
}
