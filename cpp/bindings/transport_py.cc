// Bindings for the hardware transports: cpp/include/hapticrig/transport/hardware_transports.h
// (device listing for `hapticrig devices`; hid:// and usb:// registered with the factory).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "hapticrig/transport/hardware_transports.h"
#include "hapticrig_protocol.h"
#include "json_cast.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

void InitTransport(py::module_& m) {
  RegisterHardwareTransports();
  m.attr("RIG_USB_VID") = HR_USB_VID;
  m.attr("RIG_USB_PID_HID") = HR_USB_PID_HID;
  m.attr("RIG_USB_PID_VENDOR") = HR_USB_PID_VENDOR;
  m.attr("RIG_PROTOCOL_VERSION") = HR_PROTOCOL_VERSION;
  m.def(
      "list_attached_rigs",
      []() {
        std::vector<std::string> problems;
        std::vector<AttachedRig> rigs;
        {
          py::gil_scoped_release release;
          rigs = ListAttachedRigs(&problems);
        }
        py::list out;
        for (const AttachedRig& r : rigs) {
          py::dict d(JsonToPy(ToJson(r.info)));
          d["path"] = r.path;
          d["error"] = r.error;
          out.append(d);
        }
        py::dict result;
        result["rigs"] = out;
        result["problems"] = problems;
        return result;
      },
      R"doc(
Rigs attached now: HID firmware (hid://1209:4852, hidraw via hidapi) and
vendor-class firmware (usb://1209:4853, libusb). Each rig that can be opened is
asked for its DESCRIPTION report.

Returns a dict {"rigs": [...], "problems": [...]}; each rig is a dict with uri,
kind ("hid"/"usb"), name, serial, firmware_version, delta_m [m/count],
counts_per_m [counts/m], max_force_N [N], force_resolution_N [N], period_s [s],
path and error ("" if the rig was described).
"problems" lists transports that could not be searched at all (e.g. no usbfs).)doc");
}

const Registrar kReg(60, "transport", &InitTransport);

}  // namespace
}  // namespace hapticrig::bindings
