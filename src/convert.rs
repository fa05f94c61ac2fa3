//! `gastereo convert`: an official PyTorch checkpoint to safetensors, its architecture checked.

use gastereo_core::{Error, Result};
use gastereo_io::outputs;
use gastereo_models::weights::{load_pth, save_safetensors};
use gastereo_models::Arch;
use std::path::Path;

pub fn run(checkpoint: &Path, output: &Path, arch: Option<Arch>, max_disp: usize) -> Result<()> {
    outputs::check_file("-o", output)?;
    let mut ckpt = load_pth(checkpoint)?;
    // Check now that the weights fit the architecture, not at the first `infer`.
    let fits = |arch: Arch| -> Result<()> {
        let probe = gastereo_models::ganet::build(arch, max_disp, 1, arch.multiple(), arch.multiple())?;
        gastereo_models::weights::bind(&ckpt, &probe, arch).map(|_| ())
    };
    let arch = match arch {
        Some(arch) => fits(arch).map(|_| arch)?,
        None => {
            let mut misfits = Vec::new();
            let found = Arch::ALL.into_iter().find(|&a| match fits(a) {
                Ok(()) => true,
                Err(Error::Weights { detail, .. }) => {
                    misfits.push(detail);
                    false
                }
                Err(e) => {
                    misfits.push(e.to_string());
                    false
                }
            });
            found.ok_or_else(|| Error::weights(checkpoint, format!("fits no architecture: {}", misfits.join("; "))))?
        }
    };
    ckpt.arch = Some(arch);
    ckpt.max_disp = Some(max_disp);
    gastereo_core::files::atomically(output, |tmp| save_safetensors(tmp, &ckpt))?;
    eprintln!("{} tensors for {arch} written to {}", ckpt.tensors.len(), output.display());
    Ok(())
}
