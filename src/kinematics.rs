//! `trepan kinematics`: the pose of a link at given joint angles.

use anyhow::{Context, ensure};
use trepan_core::kinematics::{CVR038_URDF, SerialChain};

use crate::cli::KinematicsArgs;

pub fn run(args: &KinematicsArgs) -> anyhow::Result<()> {
    let urdf = match &args.urdf {
        Some(path) => std::fs::read_to_string(path)
            .with_context(|| format!("cannot read URDF {}", path.display()))?,
        None => CVR038_URDF.to_owned(),
    };
    // The chain runs to the requested link, so any link below the base can be asked for.
    let chain = SerialChain::from_urdf_str(&urdf, &args.base, &args.link)?;
    ensure!(
        args.q.len() == chain.dof(),
        "--q has {} values; the chain from {} to {} has {} joints ({})",
        args.q.len(),
        args.base,
        args.link,
        chain.dof(),
        chain
            .joints()
            .iter()
            .map(|j| j.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    ensure!(
        args.q.iter().all(|q| q.is_finite()),
        "--q values must be finite numbers"
    );
    let q: Vec<f64> = args.q.iter().map(|d| d.to_radians()).collect();
    for (joint, &x) in chain.joints().iter().zip(&q) {
        if x < joint.lower || x > joint.upper {
            eprintln!(
                "warning: {} = {:.3}° is outside its limits [{:.3}°, {:.3}°]",
                joint.name,
                x.to_degrees(),
                joint.lower.to_degrees(),
                joint.upper.to_degrees()
            );
        }
    }
    let pose = chain.forward(&q)?;
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let json = serde_json::json!({
        "link": args.link,
        "position_m": pose.translation.vector.as_slice(),
        "rotation": [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ],
    });
    println!("{json}");
    Ok(())
}
