//! `pgvl inspect FILE`.

use crate::stdout::outln;
use pgvl_data::{SafetensorsFile, SheetConfig, inspect, write_contact_sheet};

use crate::output::{OutKind, OutPath};
use crate::{BadInput, InspectArgs};

/// Runs `pgvl inspect`.
pub(crate) fn run(args: InspectArgs) -> anyhow::Result<()> {
    // Whatever is wrong with the file to inspect is bad input.
    let bad = |e: pgvl_data::DataError| BadInput(e.to_string());
    let file = SafetensorsFile::open(&args.file).map_err(bad)?;
    let report = inspect(&file).map_err(bad)?;
    // The contact sheet's path is checked before anything is printed.
    let claim = match &args.png {
        Some(_) if args.tiles == 0 => {
            return Err(BadInput("--tiles 0: expected at least one tile".into()).into());
        }
        Some(png) => Some(OutPath::claim(
            "--png",
            png,
            OutKind::File,
            &[("the inspected file", &args.file)],
            args.force,
        )?),
        None => None,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        outln!("{report}");
    }
    if let Some(claim) = &claim {
        let png = claim.path();
        let tiles = write_contact_sheet(&file, png, &SheetConfig { tiles: args.tiles, ..Default::default() })
            .map_err(|e| match e {
                pgvl_data::DataError::Io { .. } | pgvl_data::DataError::Png { .. } => {
                    BadInput(format!("--png {}: {e}", png.display()))
                }
                pgvl_data::DataError::InvalidConfig { field, value, expected } if field == "tiles" => {
                    BadInput(format!("--tiles {value}: expected {expected}"))
                }
                other => bad(other),
            })?;
        outln!("contact sheet  {} ({tiles} tiles)", png.display());
    }
    Ok(())
}
