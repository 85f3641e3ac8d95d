"""Loads a pwf recording the way Rerun does (its own MCAP loader, from
rerun-sdk), or an .rrd that `python -m pwf.rrd` wrote, and prints, as
JSON, what Rerun makes of it: per entity path, the rows loaded, the
archetypes they hold and the timelines they sit on, and the size of the
first image it decodes on each image entity."""
import io
import json
import sys
from collections import defaultdict

from PIL import Image
from rerun.chunk import McapReader, RrdReader

entities = defaultdict(lambda: {"rows": 0, "archetypes": set(), "timelines": set()})
first_image = {}
path = sys.argv[1]
reader = RrdReader(path) if path.endswith(".rrd") else McapReader(path)
for chunk in reader.stream():
    entity = entities[chunk.entity_path]
    batch = chunk.to_record_batch()
    fields = {f.name: f for f in batch.schema}
    archetypes = {
        f.metadata[b"rerun:archetype"].decode().removeprefix("rerun.archetypes.")
        for f in batch.schema
        if f.metadata and b"rerun:archetype" in f.metadata
    }
    # The recording's own properties are static; data rows are on timelines.
    if chunk.timeline_names:
        entity["rows"] += chunk.num_rows
    entity["archetypes"] |= archetypes
    entity["timelines"] |= set(chunk.timeline_names)
    if "EncodedImage:blob" in fields and chunk.entity_path not in first_image and chunk.num_rows:
        blob = batch.column("EncodedImage:blob")[0].as_py()[0]
        first_image[chunk.entity_path] = list(Image.open(io.BytesIO(bytes(blob))).size)

print(json.dumps({
    path: {
        "rows": e["rows"],
        "archetypes": sorted(e["archetypes"]),
        "timelines": sorted(e["timelines"]),
        "first_image": first_image.get(path),
    }
    for path, e in sorted(entities.items())
}))
