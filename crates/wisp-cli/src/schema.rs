//! `wisp schema`: the JSON Schema of scene files.

use crate::error::CliError;

/// Arguments of `wisp schema` (none).
#[derive(Debug, clap::Args)]
pub struct SchemaArgs {}

/// `wisp schema`.
pub fn run(_args: &SchemaArgs) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(&wisp_scene::json_schema())
        .map_err(|e| CliError::internal(format!("serialising the schema: {e}")))?;
    out!("{text}");
    Ok(())
}
