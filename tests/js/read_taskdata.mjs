// Reads an ISOXML TaskData folder with dev4Agriculture's isoxml package and
// prints what it found as JSON: the tests compare it with what tlog wrote.
// Usage: node read_taskdata.mjs <folder holding TASKDATA.XML>
import { readFileSync, readdirSync } from 'node:fs'
import { join } from 'node:path'
import JSZip from 'jszip'
import { ISOXMLManager } from 'isoxml'

const dir = process.argv[2]
const zip = new JSZip()
for (const name of readdirSync(dir)) {
  zip.file(`TASKDATA/${name}`, readFileSync(join(dir, name)))
}
const data = await zip.generateAsync({ type: 'uint8array' })
const manager = new ISOXMLManager()
await manager.parseISOXMLFile(data, 'application/zip')
const root = manager.rootElement.attributes
const out = {
  warnings: manager.getWarnings(),
  version: [root.VersionMajor, root.VersionMinor],
  software: root.ManagementSoftwareManufacturer,
  partfields: (root.Partfield || []).map(p => ({ designator: p.attributes.PartfieldDesignator, area: p.attributes.PartfieldArea })),
  devices: (root.Device || []).map(d => ({ designator: d.attributes.DeviceDesignator })),
  tasks: []
}
for (const task of root.Task || []) {
  const t = {
    designator: task.attributes.TaskDesignator,
    status: task.attributes.TaskStatus,
    proprietary: Object.assign({}, task.attributes.ProprietaryAttributes || {}),
    timeLogs: []
  }
  for (const tlg of task.attributes.TimeLog || []) {
    const parsed = tlg.parseBinaryFile()
    const recs = parsed.timeLogs
    const pick = i => {
      const r = recs[i]
      return { time: r.time.toISOString(), position: r.position, values: r.values }
    }
    t.timeLogs.push({
      filename: tlg.attributes.Filename,
      parsingErrors: tlg.parsingErrors,
      records: recs.length,
      validPositions: recs.filter(r => r.isValidPosition).length,
      bbox: parsed.bbox,
      valuesInfo: parsed.valuesInfo.map(v => ({
        ddi: v.DDINumber, key: v.valueKey, unit: v.unit, scale: v.scale, offset: v.offset,
        name: v.DDEntityName, min: v.minValue, max: v.maxValue
      })),
      first: recs.length ? pick(0) : null,
      last: recs.length ? pick(recs.length - 1) : null,
      sample: recs.length ? pick(Math.floor(recs.length / 2)) : null
    })
  }
  out.tasks.push(t)
}
process.stdout.write(JSON.stringify(out))
