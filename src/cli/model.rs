//! `quadposnet model check` and `eval` flags (clap); each converts to the clap-free argument
//! struct of its library function.

use std::path::PathBuf;

use clap::Args;

/// `quadposnet model check FILE.onnx`
#[derive(Debug, Clone, Args)]
pub struct ModelCheckCli {
    /// ONNX file; its sidecar `FILE.toml` must sit beside it.
    pub file: PathBuf,
}

impl ModelCheckCli {
    /// Runs the check and prints the report; returns an error on any contract violation.
    pub fn run(&self) -> Result<(), crate::app::Error> {
        crate::app::model_check(&self.file)
    }
}

/// `quadposnet eval --dataset d3 --arch sh,mh,quadnet --seeds 3`
#[derive(Debug, Clone, Args)]
pub struct EvalCli {
    /// Datasets, comma separated: d2, d3, cf.
    #[arg(long, value_delimiter = ',', default_value = "d2,d3,cf")]
    pub dataset: Vec<String>,
    /// Methods, comma separated: sh, mh, quadnet, sh-heading, mh-heading, with the model
    /// suffixes -nll, -allimu, -cos, -aug and the modes +imus, +ens (e.g. mh-heading-cos+ens);
    /// `d3:` before one makes it a row of D3 only. The strapdown INS row is always added.
    #[arg(long, value_delimiter = ',', default_value = "sh,mh,quadnet")]
    pub arch: Vec<String>,
    /// Number of seeds (models `<dataset>-<arch>-s<k>.onnx`, k = 0..seeds).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Folder with the models and `split.toml`.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// The shared data folder (default: $QUADPOSNET_SHARED/data or ../shared/data).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Where to write plots and the Markdown table.
    #[arg(long, default_value = "target/eval")]
    pub out: PathBuf,
    /// Only these test trajectories (default: all of the split's test set); validation runs
    /// may be named too, and `val` evaluates on all of the split's validation runs instead.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
}

impl EvalCli {
    /// The clap-free argument struct.
    pub fn to_args(&self) -> Result<crate::eval::EvalArgs, String> {
        let datasets = self
            .dataset
            .iter()
            .map(|d| {
                crate::dataset::DatasetId::parse(d).ok_or_else(|| format!("unknown dataset {d:?}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let archs = self
            .arch
            .iter()
            .map(|a| crate::eval::Method::parse(a).ok_or_else(|| format!("unknown arch {a:?}")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(crate::eval::EvalArgs {
            datasets,
            archs,
            seeds: self.seeds,
            models_dir: self.models.clone(),
            data_root: self
                .data
                .clone()
                .unwrap_or_else(crate::eval::default_data_root),
            out_dir: self.out.clone(),
            only: self.only.clone(),
        })
    }
}
