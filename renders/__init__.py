"""renders: the composed USD stage rendered back with Mitsuba 3 (DESIGN §5, paper §VIII).

One job per module: `variants` (which Mitsuba variant works here), `shot_reader` (stage →
plain numpy data, no mitsuba), `scene` (that data → a Mitsuba scene dict), `render` (frames
out, updating the scene per frame), `output` (mp4 or a frames directory) and `command`
(`walkcap render`). Mitsuba is imported only inside functions that render, so importing this
package (and `walkcap --help`) stays fast.
"""
