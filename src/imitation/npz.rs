//! Import of baselines-style expert data (`.npz` as written by `np.savez`): `obs` and `acs`,
//! either `[trajectories, T, dim]` or `[pairs, dim]`, with `ep_rets` and, optionally, the
//! trajectories' lengths (`ep_lens` or `lens`).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// A numpy array read from a `.npy` member, as f64.
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

/// Parses a `.npy` (format 1.0–3.0) holding little-endian f64, f32 or i64 values in C order.
pub fn parse_npy(bytes: &[u8], name: &str) -> Result<NpyArray> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        bail!("{name} is not a .npy array");
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => (u32::from_le_bytes(bytes[8..12].try_into()?) as usize, 12),
        v => bail!("{name}: unsupported .npy version {v}"),
    };
    let header = std::str::from_utf8(bytes.get(start..start + header_len).context("truncated .npy header")?)?;
    let field = |key: &str| -> Result<&str> {
        let at = header.find(&format!("'{key}'")).with_context(|| format!("{name}: no {key} in the .npy header"))?;
        Ok(header[at + key.len() + 2..].trim_start_matches([':', ' ']))
    };
    let descr = field("descr")?;
    let descr = &descr[1..descr[1..].find('\'').context("bad descr")? + 1];
    if field("fortran_order")?.starts_with("True") {
        bail!("{name}: Fortran-ordered arrays are not supported; save with np.ascontiguousarray");
    }
    let shape_text = field("shape")?;
    let shape_text = &shape_text[1..shape_text.find(')').context("bad shape")?];
    let shape: Vec<usize> =
        shape_text.split(',').map(str::trim).filter(|s| !s.is_empty()).map(str::parse).collect::<Result<_, _>>()?;
    let count = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d)).context("shape overflows")?;
    let body = &bytes[start + header_len..];
    let width = match descr {
        "<f8" | "<i8" => 8,
        "<f4" | "<i4" => 4,
        other => bail!("{name}: dtype {other} is not supported (use float64 or float32)"),
    };
    if count.checked_mul(width).is_none_or(|bytes| body.len() < bytes) {
        bail!("{name}: truncated data ({} bytes for {count} values)", body.len());
    }
    let data = body[..count * width]
        .chunks_exact(width)
        .map(|c| match descr {
            "<f8" => f64::from_le_bytes(c.try_into().unwrap()),
            "<i8" => i64::from_le_bytes(c.try_into().unwrap()) as f64,
            "<f4" => f32::from_le_bytes(c.try_into().unwrap()) as f64,
            _ => i32::from_le_bytes(c.try_into().unwrap()) as f64,
        })
        .collect();
    Ok(NpyArray { shape, data })
}

/// Every member of a `.npz`, by name without the `.npy` suffix.
pub fn read_npz(path: &Path) -> Result<BTreeMap<String, NpyArray>> {
    let file = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut archive = zip::ZipArchive::new(file).with_context(|| {
        format!("{} is not a valid .npz (zip) file; it may be truncated or corrupt", path.display())
    })?;
    let mut out = BTreeMap::new();
    for i in 0..archive.len() {
        let mut member = archive.by_index(i)?;
        let name = member.name().trim_end_matches(".npy").to_string();
        let mut bytes = Vec::new();
        member.read_to_end(&mut bytes)?;
        out.insert(name.clone(), parse_npy(&bytes, &name)?);
    }
    Ok(out)
}

/// Expert trajectories read from an archive, concatenated.
pub struct Trajectories {
    pub obs: Vec<f64>,
    pub actions: Vec<f64>,
    pub lengths: Vec<usize>,
    /// NaN where the archive holds no `ep_rets`.
    pub returns: Vec<f64>,
}

/// Trajectories from a baselines-style archive.
pub fn baselines_trajectories(path: &Path, obs_dim: usize, act_dim: usize) -> Result<Trajectories> {
    let shown = path.display().to_string();
    let arrays = read_npz(path)?;
    let get = |k: &str| arrays.get(k).with_context(|| format!("{shown} has no '{k}' array"));
    let (obs, acs) = (get("obs")?, get("acs")?);
    if obs.shape.last() != Some(&obs_dim) || acs.shape.last() != Some(&act_dim) {
        bail!("{shown}: obs {:?} and acs {:?} do not end in ({obs_dim}) and ({act_dim})", obs.shape, acs.shape);
    }
    let lens = arrays.get("ep_lens").or(arrays.get("lens"));
    let (obs_out, acs_out, lengths) = match obs.shape.len() {
        // [trajectories, T, dim]: each trajectory padded to T; its length is T unless given.
        3 => {
            let (n, t) = (obs.shape[0], obs.shape[1]);
            let lengths: Vec<usize> = match lens {
                Some(l) => l.data.iter().map(|&v| v as usize).collect(),
                None => vec![t; n],
            };
            if lengths.len() != n || lengths.iter().any(|&l| l > t || l == 0) {
                bail!("{shown}: trajectory lengths {lengths:?} do not fit obs of shape {:?}", obs.shape);
            }
            let (mut o, mut a) = (Vec::new(), Vec::new());
            for (i, &len) in lengths.iter().enumerate() {
                o.extend_from_slice(&obs.data[i * t * obs_dim..(i * t + len) * obs_dim]);
                a.extend_from_slice(&acs.data[i * t * act_dim..(i * t + len) * act_dim]);
            }
            (o, a, lengths)
        }
        // [pairs, dim]: lengths are needed to split it.
        2 => {
            let l = lens.with_context(|| format!("{shown}: flat obs need an 'ep_lens' array"))?;
            let lengths: Vec<usize> = l.data.iter().map(|&v| v as usize).collect();
            if lengths.iter().sum::<usize>() != obs.shape[0] || acs.shape[0] != obs.shape[0] {
                bail!("{shown}: ep_lens sum to {} but obs has {} rows", lengths.iter().sum::<usize>(), obs.shape[0]);
            }
            (obs.data.clone(), acs.data.clone(), lengths)
        }
        _ => bail!("{shown}: obs has shape {:?}; expected 2 or 3 axes", obs.shape),
    };
    let returns = match arrays.get("ep_rets") {
        Some(r) if r.data.len() == lengths.len() => r.data.clone(),
        Some(r) => bail!("{shown}: ep_rets has {} entries for {} trajectories", r.data.len(), lengths.len()),
        None => vec![f64::NAN; lengths.len()],
    };
    Ok(Trajectories { obs: obs_out, actions: acs_out, lengths, returns })
}
